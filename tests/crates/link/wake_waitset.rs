//! The wake hook connected to an iceoryx2 notifier: a WaitSet-based event loop wakes on Zenoh
//! input. The hook runs on a Zenoh thread, so the notifier is of iceoryx2's thread-safe
//! service variant (`ipc_threadsafe`); the loop's listener and WaitSet are of the same variant.

use std::net::TcpListener;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ipc_types::iceoryx2::prelude::*;
use ipc_types::iceoryx2::service::ipc_threadsafe;
use ipc_types::messages::Measurement;
use stc_link::wire::Message;
use stc_link::{Endpoint, Keys, LinkConfig, ZenohLink};

type Ts = ipc_threadsafe::Service;

#[test]
fn zenoh_input_wakes_an_iceoryx2_waitset() {
    let node = NodeBuilder::new().create::<Ts>().unwrap();
    let name = ServiceName::new(&format!("stc-link-test/wake/{}", std::process::id())).unwrap();
    let events = node.service_builder(&name).event().open_or_create().unwrap();
    let notifier = Arc::new(events.notifier_builder().create().unwrap());
    let listener = events.listener_builder().create().unwrap();
    let waitset = WaitSetBuilder::new().create::<Ts>().unwrap();
    let guard = waitset.attach_notification(&listener).unwrap();

    let n = notifier.clone();
    let hook: stc_link::WakeHook = Arc::new(move || {
        let _ = n.notify();
    });
    let addr = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    let centre = ZenohLink::open(&LinkConfig::new(Endpoint::listen_on(addr)), Some(hook)).unwrap();
    let robot = ZenohLink::open(&LinkConfig::new(Endpoint::connect_to(addr)), None).unwrap();
    let keys = Keys::new("wake-test").unwrap();
    let uplink = centre.subscribe(&keys.uplink(0)).unwrap();
    let publisher = robot.publisher(&keys.uplink(0), 0).unwrap();

    // The robot keeps sending until the centre's loop, blocked in the WaitSet, is woken.
    let sender = std::thread::spawn(move || {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            publisher
                .send(&Message::Measurement(Measurement::default()))
                .unwrap();
            std::thread::sleep(Duration::from_millis(50));
        }
    });
    let mut woken = false;
    let mut frames = 0;
    let start = Instant::now();
    while !woken && start.elapsed() < Duration::from_secs(10) {
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        let _ = listener.try_wait(|_| {});
                        woken = true;
                    }
                    CallbackProgression::Continue
                },
                Duration::from_secs(10),
            )
            .unwrap();
    }
    assert!(woken, "the WaitSet was not woken by Zenoh input");
    frames += uplink.drain(|_| {});
    assert!(frames >= 1, "woken, but no frame queued");
    drop(robot);
    let _ = sender.join();
}
