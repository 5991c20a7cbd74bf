//! The setup search: start headings, the score against the paper, a tiny search.

use stc_experiments::montecarlo::Summary;
use stc_experiments::search::{
    relative_errors, search_over, search_to_csv, search_to_markdown, start, Check, Dimensions, Heading,
    RowFigures, Starts, Stepping,
};
use stc_experiments::TableId;

#[test]
fn headings_face_the_target_or_away_and_distances_follow_the_radial_law() {
    for heading in [Heading::Facing, Heading::Aligned] {
        let starts = Starts {
            in_distance: true,
            heading,
        };
        let (mut facing, mut away) = (0, 0);
        for i in 0..200 {
            let p = start(TableId::Reach, starts, 50.0, 1, i);
            let bearing = (-p.y).atan2(-p.x);
            let off = stc_core::kinematics::wrap_angle(p.theta - bearing).abs();
            if off < 1e-9 {
                facing += 1;
            } else {
                assert!((off - std::f64::consts::PI).abs() < 1e-9, "{heading:?} {p:?}");
                away += 1;
            }
            assert!(p.x.hypot(p.y) <= 50.0 + 1e-9);
        }
        match heading {
            Heading::Facing => assert_eq!(away, 0),
            _ => assert!(facing > 70 && away > 70, "{facing} {away}"),
        }
    }
    // The same run gets the same position whatever the heading.
    let a = start(
        TableId::Track,
        Starts {
            in_distance: false,
            heading: Heading::Uniform,
        },
        3.0,
        2,
        5,
    );
    let b = start(
        TableId::Track,
        Starts {
            in_distance: false,
            heading: Heading::Facing,
        },
        3.0,
        2,
        5,
    );
    assert_eq!((a.x, a.y), (b.x, b.y));
}

#[test]
fn the_score_is_zero_for_the_papers_own_numbers_and_grows_with_the_error() {
    let paper = &stc_experiments::paper::PAPER_TABLE_1;
    let exact: Vec<RowFigures> = paper
        .iter()
        .map(|p| RowFigures {
            updates: Summary {
                mean: p.avg_updates.unwrap_or(80_000.0),
                std: p.std_updates.unwrap_or(0.0),
            },
            d_rms_m: Summary {
                mean: p.avg_d_rms_m,
                std: p.std_d_rms_m,
            },
        })
        .collect();
    let e = relative_errors(&exact, paper);
    // 7 rows × 2 d_RMS figures, AVG and STD Upd of the 4 self-triggered rows.
    assert_eq!(e.len(), 22);
    assert!(e.iter().all(|x| *x == 0.0));
    let mut off = exact.clone();
    off[6].updates.mean *= 2.0;
    let e = relative_errors(&off, paper);
    assert_eq!(e.iter().cloned().fold(0.0, f64::max), 1.0);
}

#[test]
fn a_tiny_search_scores_every_setup_and_sorts_them() {
    let d = Dimensions {
        starts: vec![Starts {
            in_distance: true,
            heading: Heading::Aligned,
        }],
        steppings: vec![Stepping::Euler100Ms],
        checks: vec![Check::Fine, Check::Every100Ms],
        tolerances: vec![0.01],
        v0s: vec![0.01, 0.1],
    };
    let r = search_over(TableId::Reach, &d, 2, 2, 1, Some(2), &|| {}).unwrap();
    assert_eq!(r.scored.len(), d.setups());
    assert_eq!(d.setups(), 4);
    assert!(r
        .scored
        .windows(2)
        .all(|w| w[0].rms_relative_error <= w[1].rms_relative_error));
    // Periodic rows: exactly the paper's update counts.
    for x in &r.scored {
        assert_eq!(x.rows[1].updates.mean, 800.0);
        assert_eq!(x.rows[2].updates.mean, 80.0);
    }
    assert!(search_to_markdown(&r).contains("Best setup:"));
    assert_eq!(search_to_csv(&r).lines().count(), 1 + r.scored.len());
}
