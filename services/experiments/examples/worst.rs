use stc_experiments::*;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let table = TableId::from_number(a[1].parse().unwrap()).unwrap();
    let n: u64 = a[2].parse().unwrap();
    let poses = table.poses().unwrap();
    let sc = stc_core::preset(table.preset()).unwrap();
    let mut rows = vec![];
    for i in 0..n {
        let p = poses.draw(1, i);
        let mut out = vec![];
        for t in &a[3..] {
            let mut spec = sc.clone().with_trigger(t).unwrap().compile().unwrap();
            spec.start = p;
            let r = stc_core::simulate(&spec).unwrap();
            out.push((r.updates, r.d_rms_m, r.final_distance_m));
        }
        rows.push((i, p, out));
    }
    rows.sort_by(|a, b| (b.2[1].1 / b.2[0].1).partial_cmp(&(a.2[1].1 / a.2[0].1)).unwrap());
    for (i, p, out) in rows.iter().take(8) {
        let d0 = (p.x - poses.center.0).hypot(p.y - poses.center.1);
        println!("run {i} d0 {d0:.1} pose ({:.2},{:.2},{:.3}) {:?}", p.x, p.y, p.theta, out);
    }
}
