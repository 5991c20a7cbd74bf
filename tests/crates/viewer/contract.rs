//! The viewer's contract with its caller: binding errors name the address, the sink never
//! waits and accounts for every event, bad numbers are refused, the page is served.
//! (Real clients of the protocol and the page are in the workspace's tests/live_viewer.rs.)

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::Duration;

use stc_viewer::{Planar, PoseSample, RobotCounters, RunStart, Update, Viewer, ViewerError, ViewerOptions};

fn loopback() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

#[test]
fn a_port_in_use_is_an_error_naming_the_address() {
    let taken = TcpListener::bind(loopback()).unwrap();
    let addr = taken.local_addr().unwrap();
    let err = Viewer::bind(addr).unwrap_err();
    assert!(
        matches!(err, ViewerError::Bind { addr: a, .. } if a == addr),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(text.contains(&addr.to_string()), "{text}");
    assert!(text.to_lowercase().contains("in use"), "{text}");
}

#[test]
fn an_address_of_no_interface_is_an_error_naming_it() {
    // TEST-NET-1 (RFC 5737): never an address of this machine; nothing is sent to it.
    let addr: SocketAddr = "192.0.2.1:8765".parse().unwrap();
    let err = Viewer::bind(addr).unwrap_err();
    assert!(
        err.to_string().contains("cannot listen on 192.0.2.1:8765"),
        "{err}"
    );
}

#[test]
fn the_sink_never_waits_and_every_event_is_taken_or_counted_as_dropped() {
    let options = ViewerOptions {
        queue_capacity: 8,
        ..ViewerOptions::default()
    };
    let viewer = Viewer::bind_with(loopback(), options).unwrap();
    let sink = viewer.sink();
    let n = 50_000u64;
    let mut accepted = 0;
    for i in 0..n {
        let s = PoseSample {
            t_ns: i as i64 * 1_000_000,
            pose: Planar::new(i as f64 * 1e-3, 0.0, 0.0),
            reference: Planar::new(0.0, 0.0, 0.0),
        };
        accepted += u64::from(sink.pose(0, s));
    }
    viewer.flush();
    let stats = viewer.stats();
    assert_eq!(accepted + sink.dropped(), n);
    assert_eq!(stats.dropped, sink.dropped());
    assert_eq!(stats.events, accepted);
    assert!(
        stats.dropped > 0,
        "a queue of 8 took {n} events at once: {stats:?}"
    );
}

#[test]
fn non_finite_numbers_and_robots_out_of_range_are_refused() {
    let viewer = Viewer::bind(loopback()).unwrap();
    let sink = viewer.sink();
    sink.run(RunStart {
        robots: 1,
        ..RunStart::default()
    });
    sink.pose(
        0,
        PoseSample {
            t_ns: 0,
            pose: Planar::new(f64::NAN, 0.0, 0.0),
            reference: Planar::default(),
        },
    );
    sink.update(
        0,
        Update {
            t_ns: 0,
            x: f64::INFINITY,
            y: 0.0,
            next_t_ns: None,
        },
    );
    sink.counters(
        0,
        RobotCounters {
            d_rms: Some(f64::NAN),
            ..RobotCounters::default()
        },
    );
    sink.pose(u32::MAX, PoseSample::default());
    sink.pose(0, PoseSample::default());
    viewer.flush();
    let stats = viewer.stats();
    assert_eq!(
        (stats.events, stats.rejected, stats.dropped),
        (6, 4, 0),
        "{stats:?}"
    );
}

fn get(addr: SocketAddr, request: &str) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    s.read_to_end(&mut out).unwrap();
    String::from_utf8_lossy(&out).into_owned()
}

#[test]
fn the_page_and_its_scripts_come_from_the_same_address() {
    let viewer = Viewer::bind(loopback()).unwrap();
    let addr = viewer.local_addr();
    let page = get(addr, "GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(
        page.contains("id=\"updates\"") && page.contains("id=\"accesses\"") && page.contains("id=\"d-rms\"")
    );
    for (path, needle) in [
        ("/viewer.js", "foxglove.sdk.v1"),
        ("/foxglove-ws.js", "FoxgloveWs"),
        ("/viewer.css", "body"),
    ] {
        let r = get(
            addr,
            &format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"),
        );
        assert!(
            r.starts_with("HTTP/1.1 200") && r.contains(needle),
            "{path}: {}",
            &r[..r.len().min(200)]
        );
        assert!(
            r.to_lowercase()
                .contains("content-security-policy: default-src 'none'"),
            "{path}"
        );
    }
    let missing = get(
        addr,
        "GET /etc/passwd HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
    );
    assert!(missing.starts_with("HTTP/1.1 404"), "{missing}");
    let garbage = get(addr, "\u{1}\u{2}garbage\r\n\r\n");
    assert!(
        garbage.is_empty() || garbage.starts_with("HTTP/1.1 400"),
        "{garbage}"
    );
    // Still serving.
    assert!(get(addr, "GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").starts_with("HTTP/1.1 200"));
}
