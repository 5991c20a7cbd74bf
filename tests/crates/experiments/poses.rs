//! Random initial poses: deterministic draws in the annulus, the radial laws' means.

use stc_experiments::{PoseDistribution, Radial};
use std::f64::consts::PI;

fn dist(radial: Radial) -> PoseDistribution {
    PoseDistribution {
        center: (1.0, -2.0),
        r_min: 5.0,
        r_max: 10.0,
        radial,
    }
}

#[test]
fn draws_depend_only_on_seed_and_run_and_stay_in_the_annulus() {
    for radial in [Radial::Area, Radial::Distance] {
        let d = dist(radial);
        for run in 0..200 {
            let p = d.draw(7, run);
            assert_eq!(p, d.draw(7, run));
            let r = (p.x - 1.0).hypot(p.y + 2.0);
            assert!((5.0 - 1e-9..=10.0 + 1e-9).contains(&r), "{r}");
            assert!((-PI..PI).contains(&p.theta));
        }
        assert_ne!(d.draw(7, 0), d.draw(7, 1));
        assert_ne!(d.draw(7, 0), d.draw(8, 0));
    }
}

#[test]
fn radial_laws_have_the_expected_means() {
    let n = 4000;
    let mean = |d: PoseDistribution| {
        (0..n)
            .map(|i| {
                let p = d.draw(3, i);
                (p.x - 1.0).hypot(p.y + 2.0)
            })
            .sum::<f64>()
            / n as f64
    };
    // Uniform in distance: 7.5; uniform in area: (2/3)(b³−a³)/(b²−a²) = 7.777…
    assert!((mean(dist(Radial::Distance)) - 7.5).abs() < 0.1);
    assert!((mean(dist(Radial::Area)) - 70.0 / 9.0).abs() < 0.1);
}
