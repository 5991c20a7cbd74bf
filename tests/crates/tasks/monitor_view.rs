//! The viewer's feed of the monitor: poses thinned to the step, frames split and due.

use ipc_types::messages::ViewHeader;
use ipc_types::SliceContract;
use stc_core::{Nanos, Pose};
use stc_tasks::monitor::view::{ViewFeed, POSE_STEP};
use stc_tasks::monitor::MonitorLogic;

fn poses(from_ms: i64, to_ms: i64) -> Vec<(Nanos, Pose, Pose)> {
    (from_ms..to_ms)
        .map(|ms| {
            let t = ms * 1_000_000;
            (t, Pose::new(ms as f64, 0.0, 0.0), Pose::new(ms as f64, 1.0, 0.5))
        })
        .collect()
}

#[test]
fn poses_are_thinned_to_the_step_and_the_last_frame_ends_the_path() {
    let logic = MonitorLogic::new("s", "r", 1_000_000_000);
    let mut feed = ViewFeed::new(0);
    feed.on_poses(&poses(0, 100));
    let frames = feed.take_frames(&logic, false);
    assert_eq!(frames.len(), 1);
    let (h, items) = &frames[0];
    let times: Vec<i64> = items.iter().map(|i| i.t_ns / 1_000_000).collect();
    assert_eq!(times, [0, 20, 40, 60, 80]);
    assert_eq!(h.final_frame, 0);
    assert_eq!(SliceContract::check(h, items), Ok(()));
    assert_eq!((items[1].ref_y, items[1].ref_theta), (1.0, 0.5));
    // Nothing new, and not due yet: no frame.
    assert!(feed.take_frames(&logic, false).is_empty());
    // The last frame carries the run's last pose even between steps, once.
    let frames = feed.take_frames(&logic, true);
    assert_eq!(frames.len(), 1);
    let (h, items) = &frames[0];
    assert_eq!(h.final_frame, 1);
    assert_eq!(items.iter().map(|i| i.t_ns / 1_000_000).collect::<Vec<_>>(), [99]);
    assert!(feed.take_frames(&logic, true).is_empty());
}

#[test]
fn a_full_frame_goes_at_once_and_many_items_are_split() {
    let logic = MonitorLogic::new("s", "r", 1_000_000_000_000);
    let mut feed = ViewFeed::new(0);
    let _ = feed.take_frames(&logic, false);
    // 3 × MAX_ITEMS poses at the step: due although the period has not passed.
    let step = POSE_STEP / 1_000_000;
    let n = 3 * ViewHeader::MAX_ITEMS as i64;
    let samples: Vec<_> = poses(0, n * step).into_iter().step_by(step as usize).collect();
    feed.on_poses(&samples);
    let frames = feed.take_frames(&logic, true);
    assert_eq!(frames.len(), 3);
    assert!(frames
        .iter()
        .all(|(h, i)| i.len() == ViewHeader::MAX_ITEMS && h.item_count as usize == i.len()));
    assert_eq!(
        frames.iter().map(|(h, _)| h.final_frame).collect::<Vec<_>>(),
        [0, 0, 1]
    );
}
