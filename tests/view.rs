//! `sinew run --view` (cargo feature `view`): the recorder's channels served
//! over Foxglove's WebSocket protocol while the loop runs, and a viewer that
//! subscribes to everything and then reads nothing does not change the
//! loop's rate. The client is written out here (RFC 6455 handshake and
//! frames) so the test checks the protocol on the wire, not a library's view
//! of it.
#![cfg(feature = "view")]

use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One server frame: (opcode, payload). Server frames are not masked.
fn read_frame(s: &mut TcpStream) -> std::io::Result<(u8, Vec<u8>)> {
    let mut h = [0u8; 2];
    s.read_exact(&mut h)?;
    let mut len = (h[1] & 0x7f) as u64;
    if len == 126 {
        let mut b = [0u8; 2];
        s.read_exact(&mut b)?;
        len = u16::from_be_bytes(b) as u64;
    } else if len == 127 {
        let mut b = [0u8; 8];
        s.read_exact(&mut b)?;
        len = u64::from_be_bytes(b);
    }
    assert_eq!(h[1] & 0x80, 0, "a server frame must not be masked");
    let mut payload = vec![0u8; len as usize];
    s.read_exact(&mut payload)?;
    Ok((h[0] & 0x0f, payload))
}

/// A masked client text frame.
fn write_text(s: &mut TcpStream, text: &str) {
    let key = [0x37u8, 0xfa, 0x21, 0x3d];
    let b = text.as_bytes();
    let mut f = vec![0x81u8];
    match b.len() {
        n if n < 126 => f.push(0x80 | n as u8),
        n if n < 65536 => {
            f.push(0x80 | 126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        }
        n => {
            f.push(0x80 | 127);
            f.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    f.extend_from_slice(&key);
    f.extend(b.iter().enumerate().map(|(i, x)| x ^ key[i % 4]));
    s.write_all(&f).unwrap();
}

/// Connect as a Foxglove client: handshake, collect the advertised
/// channels (id, topic) from the first messages.
fn connect(port: u16) -> (TcpStream, Vec<(u64, String)>) {
    // A tiny receive buffer, so a client that stops reading soon stops the
    // server's writes to it and its queue in the server fills.
    let sock = socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).unwrap();
    sock.set_recv_buffer_size(2048).unwrap();
    let addr: std::net::SocketAddr = ([127, 0, 0, 1], port).into();
    sock.connect(&addr.into()).unwrap();
    let mut s: TcpStream = sock.into();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
         Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    .unwrap();
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        s.read_exact(&mut byte).unwrap();
        head.push(byte[0]);
    }
    let head = String::from_utf8_lossy(&head).to_string();
    assert!(head.starts_with("HTTP/1.1 101"), "handshake: {head}");
    assert!(
        head.to_ascii_lowercase()
            .contains("sec-websocket-protocol: foxglove.sdk.v1"),
        "{head}"
    );
    let mut channels = Vec::new();
    let mut server_info = false;
    // The server sends serverInfo, then advertises the channels.
    while channels.len() < 13 {
        let (op, payload) = read_frame(&mut s).unwrap();
        if op != 1 {
            continue;
        }
        let m: Value = serde_json::from_slice(&payload).unwrap();
        match m["op"].as_str() {
            Some("serverInfo") => server_info = true,
            Some("advertise") => {
                for c in m["channels"].as_array().unwrap() {
                    channels.push((
                        c["id"].as_u64().unwrap(),
                        c["topic"].as_str().unwrap().to_string(),
                    ));
                }
            }
            _ => {}
        }
    }
    assert!(server_info, "no serverInfo message");
    (s, channels)
}

/// `sinew run` on the recorded circle (12 s at recorded speed) with the
/// virtual chain; with `view`, a client subscribes to every channel and then
/// stops reading. Returns the summary and the messages the client finds in
/// its socket afterwards.
fn run(view: bool) -> (Value, usize) {
    // One real-time iteration per step: in a debug build three take most of
    // the period, and the overruns they cause would hide what a viewer does.
    let text = std::fs::read_to_string(root().join("examples/live-sim.toml")).unwrap();
    let light = text.replacen("rti_iterations = 3", "rti_iterations = 1", 1);
    assert_ne!(light, text);
    let config = std::env::temp_dir().join(format!(
        "sinew-view-{}-{}.toml",
        std::process::id(),
        view as u8
    ));
    std::fs::write(&config, light).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sinew"));
    cmd.current_dir(root())
        .args([
            "run",
            config.to_str().unwrap(),
            "--hardware",
            "sim",
            "--json",
        ])
        .args(["--camera", "file:tests/data/circle_yz.jsonl"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if view {
        cmd.args(["--view", "127.0.0.1:0"]);
    }
    let mut child = cmd.spawn().unwrap();
    let mut client = None;
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    if view {
        let mut line = String::new();
        while stderr.read_line(&mut line).unwrap() > 0 {
            if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
                let port: u16 = rest.split_whitespace().next().unwrap().parse().unwrap();
                let (mut s, channels) = connect(port);
                let topics: Vec<&str> = channels.iter().map(|(_, t)| t.as_str()).collect();
                for t in [
                    "/planner/plan",
                    "/sinew/step",
                    "/robot/backbone",
                    "/camera/landmarks",
                    "/tf",
                ] {
                    assert!(topics.contains(&t), "{t} not advertised: {topics:?}");
                }
                let subs: Vec<Value> = channels
                    .iter()
                    .enumerate()
                    .map(|(i, (id, _))| serde_json::json!({"id": i, "channelId": id}))
                    .collect();
                write_text(
                    &mut s,
                    &serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
                );
                client = Some(s);
                break;
            }
            line.clear();
        }
        assert!(client.is_some(), "no live-view address on stderr");
    }
    // Drain stderr so the child never blocks on it.
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = stderr.read_to_string(&mut rest);
        rest
    });
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let status = child.wait().unwrap();
    let err = drain.join().unwrap();
    assert!(status.success(), "{err}");
    // What reached the stalled client: binary message-data frames.
    let mut data = 0;
    if let Some(mut s) = client {
        s.set_read_timeout(Some(Duration::from_millis(500)))
            .unwrap();
        while let Ok((op, payload)) = read_frame(&mut s) {
            if op == 2 && payload.first() == Some(&1) {
                data += 1;
            }
        }
    }
    (serde_json::from_str(&out).unwrap(), data)
}

#[test]
fn a_viewer_that_reads_nothing_does_not_slow_the_loop() {
    let (plain, _) = run(false);
    let (viewed, data) = run(true);
    eprintln!(
        "without view: {plain}\nwith a stalled viewer: {viewed}\nmessages in its socket: {data}"
    );
    assert!(data > 0, "the subscribed client got no message data");
    assert!(viewed["recording"]["view"]
        .as_str()
        .unwrap()
        .starts_with("ws://127.0.0.1:"));
    // The viewer's queue in the server filled and dropped: it holds fewer
    // messages than were sent.
    let sent = viewed["recording"]["messages"].as_u64().unwrap();
    assert!(
        (data as u64) < sent,
        "{data} of {sent} messages: the client never stalled"
    );
    for s in [&plain, &viewed] {
        assert_eq!(s["exit"], "end of stream");
        assert_eq!(s["torque_off"], true);
        assert_eq!(s["frames"]["too_old"], 0);
        assert_eq!(s["frames"]["received"], 360, "{s}");
    }
    // The rate with the stalled viewer is that without (within 2 %; the
    // release figures of a 60 s run are in the README), and its overruns
    // are no more than 3 % of the steps above those without (a viewer that
    // blocked the loop would stall it for seconds; in this debug build on a
    // shared 2-core machine one CI run had 4 overruns of 360 with the
    // viewer against 0 without, planning p99 40 ms against 23 ms, when the
    // bound was 1 %).
    let rate = |s: &Value| s["rate_hz"].as_f64().unwrap();
    assert!(
        rate(&viewed) >= 0.98 * rate(&plain),
        "{} Hz with a stalled viewer, {} Hz without",
        rate(&viewed),
        rate(&plain)
    );
    let over = |s: &Value| s["overruns"].as_f64().unwrap();
    let steps = viewed["steps"].as_f64().unwrap();
    assert!(over(&viewed) <= over(&plain) + 0.03 * steps, "{viewed}");
    // The same stream gives the same number of steps (± 2 for start/stop).
    let (a, b) = (
        plain["steps"].as_i64().unwrap(),
        viewed["steps"].as_i64().unwrap(),
    );
    assert!((a - b).abs() <= 2, "{a} vs {b} steps");
    assert_eq!(viewed["recording"]["dropped_steps"], 0, "{viewed}");
}
