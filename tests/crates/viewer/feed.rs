//! The feed's decimated paths, robot colours and timestamps.

use stc_viewer::feed::{robot_colour, timestamp, Decimated};

#[test]
fn decimated_path_stays_bounded_and_keeps_its_ends() {
    let mut d = Decimated::new(100);
    for i in 0..10_000 {
        let t = f64::from(i) * 0.01;
        d.push(t.cos() * 2.0, t.sin() * 2.0);
    }
    assert!(d.points.len() <= 100, "{}", d.points.len());
    assert!(d.points.len() >= 50, "{}", d.points.len());
    assert_eq!(d.points[0], [2.0, 0.0]);
    let t = 9999.0 * 0.01_f64;
    let last = d.points.last().unwrap();
    assert!((last[0] - t.cos() * 2.0).hypot(last[1] - t.sin() * 2.0) <= d.step);
}

#[test]
fn decimated_path_publishes_increments_then_whole_after_thinning() {
    let mut d = Decimated::new(8);
    d.push(0.0, 0.0);
    d.push(1.0, 0.0);
    assert_eq!(d.take_new(), (true, vec![[0.0, 0.0], [1.0, 0.0]]));
    d.push(2.0, 0.0);
    assert_eq!(d.take_new(), (false, vec![[2.0, 0.0]]));
    assert_eq!(d.take_new(), (false, vec![]));
    for i in 3..20 {
        d.push(f64::from(i), 0.0);
    }
    let (whole, points) = d.take_new();
    assert!(whole);
    assert_eq!(points, d.points);
}

#[test]
fn colours_are_valid_and_distinct() {
    let a = robot_colour(0);
    let b = robot_colour(1);
    for c in [a, b] {
        for v in [c.r, c.g, c.b] {
            assert!((0.0..=1.0).contains(&v), "{c:?}");
        }
    }
    assert_ne!((a.r, a.g, a.b), (b.r, b.g, b.b));
}

#[test]
fn timestamps_split_and_clamp() {
    let t = timestamp(1_500_000_001);
    assert_eq!((t.sec(), t.nsec()), (1, 500_000_001));
    let t = timestamp(-5);
    assert_eq!((t.sec(), t.nsec()), (0, 0));
}
