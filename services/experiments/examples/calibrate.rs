use stc_experiments::montecarlo::*;
use stc_experiments::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let table = TableId::from_number(a[1].parse().unwrap()).unwrap();
    let radial = if a[2] == "area" { Radial::Area } else { Radial::Distance };
    let r_min: f64 = a[3].parse().unwrap();
    let r_max: f64 = a[4].parse().unwrap();
    let runs: u64 = a[5].parse().unwrap();
    let trig: Vec<Strategy> = a[6..].iter().map(|t| Strategy { label: t.clone(), trigger: t.clone() }).collect();
    let mut poses = table.poses().unwrap();
    poses.radial = radial; poses.r_min = r_min; poses.r_max = r_max;
    let t0 = std::time::Instant::now();
    let t = run_monte_carlo(table, poses, &trig, &MonteCarloConfig { runs, seed: 1, jobs: None }, &in_process, &|| {}).unwrap();
    for r in &t.rows {
        println!("{:<14} upd {:>9.2} ± {:>8.2}  rms {:>8.3} ± {:>8.3}", r.strategy.trigger, r.updates.mean, r.updates.std, r.d_rms_m.mean, r.d_rms_m.std);
    }
    eprintln!("{:?}", t0.elapsed());
}
