//! The Zenoh session's endpoints and config, and the peer watch's first event.

use stc_link::session::{first_seen_alive, Endpoint, LinkConfig, PeerEvent};
use std::sync::mpsc;
use std::time::Duration;

#[test]
fn endpoints_are_validated() {
    assert_eq!(
        Endpoint::listen("tcp/0.0.0.0:7447").unwrap().locator(),
        "tcp/0.0.0.0:7447"
    );
    assert!(Endpoint::listen("tcp/[::]:7447").is_ok());
    assert!(Endpoint::connect("tcp/robot-1.local:7447").is_ok());
    assert!(Endpoint::connect("tcp/[::1]:1").is_ok());
    let bad = [
        ("udp/127.0.0.1:7447", "only TCP"),
        ("quic/127.0.0.1:7447", "only TCP"),
        ("127.0.0.1:7447", "only TCP"),
        ("tcp/127.0.0.1", "missing :PORT"),
        ("tcp/127.0.0.1:0", "PORT"),
        ("tcp/127.0.0.1:70000", "PORT"),
        ("tcp/127.0.0.1:x", "PORT"),
        ("tcp/:7447", "missing HOST"),
        ("tcp/::1:7447", "brackets"),
        ("tcp/[nope]:7447", "IPv6"),
        ("tcp/127.0.0.1:7447?prio=1", "no path"),
        ("tcp/127.0.0.1:7447#iface=lo", "no path"),
        ("tcp/host_name:7447", "HOST"),
    ];
    for (s, why) in bad {
        let e = Endpoint::connect(s).unwrap_err();
        assert!(e.to_string().contains(why), "{s}: {e}");
    }
    let e = Endpoint::listen("tcp/localhost:7447").unwrap_err();
    assert!(e.to_string().contains("IP address"), "{e}");
}

#[test]
fn a_peer_reported_gone_before_alive_is_not_alive() {
    let seen = |events: &[PeerEvent]| {
        let (tx, rx) = mpsc::channel();
        for e in events {
            tx.send(e.clone()).unwrap();
        }
        first_seen_alive(&rx, Duration::from_millis(10))
    };
    let key = || "stc/link/alive/centre".to_string();
    // Gone, then the stale report of the token the watch was declared with.
    assert!(!seen(&[PeerEvent::Gone(key()), PeerEvent::Alive(key())]));
    assert!(seen(&[PeerEvent::Alive(key()), PeerEvent::Gone(key())]));
    assert!(!seen(&[]), "nothing seen");
}

#[test]
fn the_zenoh_config_is_tcp_only_without_scouting() {
    let cfg = LinkConfig::new(Endpoint::connect("tcp/127.0.0.1:7447").unwrap());
    let z = cfg.zenoh_config().unwrap();
    let text = format!("{z}");
    assert!(text.contains("tcp/127.0.0.1:7447"), "{text}");
    assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
    assert_eq!(z.get_json("scouting/gossip/enabled").unwrap(), "false");
    assert_eq!(z.get_json("connect/exit_on_failure").unwrap(), "true");
    assert_eq!(z.get_json("listen/endpoints").unwrap(), "[]");
    assert_eq!(z.get_json("transport/link/tx/lease").unwrap(), "2000");
}
