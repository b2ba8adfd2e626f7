//! Crash safety: `kill -9` the server in the middle of a stream of label saves, restart it, and
//! every save that was answered 200 is there; `PRAGMA integrity_check` is ok.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

fn grasplab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_grasplab"))
}

/// Starts `grasplab serve` on a free port and returns it with its address.
fn start(data: &std::path::Path) -> (Child, String) {
    let mut child = grasplab()
        .args(["serve", "--bind", "127.0.0.1:0", "--no-demo", "--models", "no-models-here", "--data"])
        .arg(data)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let addr = line.trim().strip_prefix("grasplab serving http://").unwrap_or_else(|| panic!("{line:?}")).to_string();
    (child, addr)
}

/// One HTTP/1.1 request; `None` when the connection fails (the server is gone).
fn request(addr: &str, method: &str, path: &str, body: &str) -> Option<(u16, Value)> {
    let mut s = TcpStream::connect(addr).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).ok()?;
    s.write_all(body.as_bytes()).ok()?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).ok()?;
    let text = String::from_utf8_lossy(&raw);
    let status: u16 = text.split_whitespace().nth(1)?.parse().ok()?;
    let json = text.split("\r\n\r\n").nth(1).and_then(|b| serde_json::from_str(b).ok()).unwrap_or(Value::Null);
    Some((status, json))
}

fn labels(i: usize) -> Vec<Value> {
    let x = 20.0 + (i % 60) as f64;
    vec![json!({"class": "positive", "points": [[x, 30.0], [x + 12.0, 30.0], [x + 12.0, 38.0], [x, 38.0]]})]
}

#[test]
fn kill_9_during_label_saves_loses_no_answered_save() {
    let dir = tempfile::tempdir().unwrap();
    let scenes = dir.path().join("scenes");
    let data = dir.path().join("data");
    let ok = grasplab()
        .args(["synth", "--scenes", "1", "--width", "160", "--height", "120", "--out"])
        .arg(&scenes)
        .output()
        .unwrap();
    assert!(ok.status.success());
    assert!(grasplab().arg("import").arg(&scenes).arg("--data").arg(&data).output().unwrap().status.success());

    for round in 0..3 {
        let (mut child, addr) = start(&data);
        let (status, current) = request(&addr, "GET", "/api/scenes/1/labels", "").unwrap();
        assert_eq!(status, 200);
        let mut version = current["version"].as_i64().unwrap();
        // The killer strikes at a different moment each round, mid-stream.
        let pid = child.id();
        let killer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300 + 250 * round));
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        });
        let mut acked: Option<(i64, usize)> = None;
        let mut in_flight: Option<usize> = None;
        let started = Instant::now();
        for i in 0.. {
            let body = json!({"version": version, "labels": labels(i)}).to_string();
            in_flight = Some(i);
            match request(&addr, "PUT", "/api/scenes/1/labels", &body) {
                Some((200, v)) => {
                    version = v["version"].as_i64().unwrap();
                    acked = Some((version, i));
                }
                Some((status, v)) => panic!("save {i} answered {status}: {v}"),
                None => break,
            }
            assert!(started.elapsed() < Duration::from_secs(30), "the server was never killed");
        }
        killer.join().unwrap();
        let _ = child.wait();
        let (acked_version, acked_i) = acked.expect("some saves were answered before the kill");

        let (mut child, addr) = start(&data);
        let (status, now) = request(&addr, "GET", "/api/scenes/1/labels", "").unwrap();
        assert_eq!(status, 200);
        let stored_version = now["version"].as_i64().unwrap();
        let stored: Vec<Value> = now["labels"].as_array().unwrap().iter().map(|l| l["points"].clone()).collect();
        let points = |i: usize| labels(i).iter().map(|l| l["points"].clone()).collect::<Vec<_>>();
        // Every answered save survived; the one in flight at the kill may have committed too.
        if stored_version == acked_version {
            assert_eq!(stored, points(acked_i), "round {round}");
        } else {
            assert_eq!(stored_version, acked_version + 1, "round {round}: only the save in flight may be extra");
            assert_eq!(stored, points(in_flight.unwrap()), "round {round}");
        }
        child.kill().unwrap();
        let _ = child.wait();
    }
    let store = grasplab::store::Store::open_dir(&data).unwrap();
    assert_eq!(store.integrity_check().unwrap(), Ok(()));
}
