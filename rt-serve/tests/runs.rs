//! The service driving real `rt-runner run` children: start, live frames, tuning, stop,
//! files and archives, one run at a time, live-client limits, and children that crash,
//! hang or are killed. After each, the service answers and the run folders are valid.

mod common;

use std::time::Duration;

use common::{crane_run_file, http, next_json, start_run, wait_ended, ws, Service, TempDir};
use serde_json::Value;

const TOKEN: &str = "runs-test-token";

/// A run folder is valid: `serve.json` names how the child ended; `report.json`, when
/// there is one, is JSON with its cycles.
fn assert_folder_valid(root: &std::path::Path, id: &str) -> Value {
    let dir = root.join("runs").join(id);
    let serve: Value =
        serde_json::from_slice(&std::fs::read(dir.join("serve.json")).unwrap()).unwrap();
    assert_eq!(serve["id"], id);
    assert!(
        serve["exit"].as_str().unwrap().starts_with("exit status")
            || serve["exit"]
                .as_str()
                .unwrap()
                .starts_with("killed by signal")
    );
    if let Ok(b) = std::fs::read(dir.join("report.json")) {
        let rep: Value = serde_json::from_slice(&b).unwrap();
        assert!(rep["cycles"].is_u64(), "{rep}");
    }
    assert!(
        !root.join("runs").join(format!(".{id}.sock")).exists(),
        "the socket was left"
    );
    serve
}

#[test]
fn start_watch_tune_stop_and_fetch() {
    let root = TempDir::new("e2e");
    crane_run_file(root.path(), "crane-live.toml", 1000, 60_000, true);
    let svc = Service::start(root.path(), &["--max-live-clients", "2"], Some(TOKEN));
    let id = start_run(&svc, "crane-live.toml", "");
    // One run at a time: 409 with the running run's id.
    let r = svc.call(
        "POST",
        "/api/v1/runs",
        Some("{\"run_file\": \"crane-live.toml\"}"),
    );
    assert_eq!(r.status, 409, "{}", r.text());
    assert_eq!(r.json()["running"], id.as_str());
    // Live figures while it runs.
    let r = svc.call("GET", &format!("/api/v1/runs/{id}"), None).json();
    assert_eq!(r["status"], "running", "{r}");
    assert!(
        r["live"]["columns"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c == "x.cart_pos"),
        "{r}"
    );
    // The service's threads are SCHED_OTHER and off the run's RT CPU (1 in the crane's file).
    if common::online_cpus() > 1 {
        for (tid, policy, cpus) in common::threads_of(svc.pid()) {
            assert_eq!(policy, 0, "thread {tid} of the service is not SCHED_OTHER");
            assert!(
                !cpus.contains(&1),
                "thread {tid} of the service may run on the RT CPU: {cpus:?}"
            );
        }
    }
    let listed = svc.call("GET", "/api/v1/runs", None).json();
    assert_eq!(listed["runs"][0]["id"], id.as_str());
    assert_eq!(listed["runs"][0]["status"], "running");
    // The WebSocket with the header, then with the subprotocol, then with a ticket.
    let auth = format!("Bearer {TOKEN}");
    let path = format!("/api/v1/runs/{id}/live?columns=x.cart_pos,u.u_cart");
    let mut a = ws(svc.port, &path, &[("Authorization", auth.as_str())]).unwrap();
    assert_eq!(next_json(&mut a).unwrap()["type"], "subscribed");
    let mut frames = Vec::new();
    while frames.len() < 10 {
        let f = next_json(&mut a).expect("frames until the run ends");
        if f["type"] == "frame" {
            frames.push(f);
        }
    }
    for f in &frames {
        let s = &f["signals"]["x.cart_pos"];
        let (min, max, last) = (
            s["min"].as_f64().unwrap(),
            s["max"].as_f64().unwrap(),
            s["last"].as_f64().unwrap(),
        );
        assert!(min <= last && last <= max, "{f}");
        assert!(f["first_step"].as_u64() <= f["last_step"].as_u64(), "{f}");
        assert!(
            f["signals"].get("x.swing").is_none(),
            "a column not asked for: {f}"
        );
    }
    let steps: Vec<u64> = frames
        .iter()
        .map(|f| f["last_step"].as_u64().unwrap())
        .collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    let proto = format!("rt-runner.v1, bearer.{TOKEN}");
    let mut b = ws(
        svc.port,
        &path,
        &[("Sec-WebSocket-Protocol", proto.as_str())],
    )
    .unwrap();
    assert_eq!(next_json(&mut b).unwrap()["type"], "subscribed");
    // A third live client is one too many (--max-live-clients 2).
    match ws(svc.port, &path, &[("Authorization", auth.as_str())]) {
        Err(tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 503),
        other => panic!("a third live client: {:?}", other.map(|_| ())),
    }
    drop(b);
    std::thread::sleep(Duration::from_millis(300));
    let t = svc
        .call(
            "POST",
            "/api/v1/tickets",
            Some(&format!("{{\"kind\": \"live\", \"run\": \"{id}\"}}")),
        )
        .json();
    let ticket = t["ticket"].as_str().unwrap();
    let tpath = format!("/api/v1/runs/{id}/live?ticket={ticket}");
    let mut c = ws(svc.port, &tpath, &[]).unwrap();
    assert_eq!(next_json(&mut c).unwrap()["type"], "subscribed");
    drop(c);
    std::thread::sleep(Duration::from_millis(300));
    match ws(svc.port, &tpath, &[]) {
        Err(tungstenite::Error::Http(resp)) => {
            assert_eq!(resp.status(), 401, "a ticket is used once")
        }
        other => panic!("a used ticket: {:?}", other.map(|_| ())),
    }
    match ws(
        svc.port,
        &format!("/api/v1/runs/{id}/live?columns=x.nothing"),
        &[("Authorization", auth.as_str())],
    ) {
        Err(tungstenite::Error::Http(resp)) => assert_eq!(resp.status(), 422, "an unknown column"),
        other => panic!("an unknown column: {:?}", other.map(|_| ())),
    }
    let r = http(
        svc.port,
        "GET",
        &format!("/api/v1/runs/{id}/live"),
        &[("Authorization", auth.as_str())],
        b"",
    );
    assert_eq!(r.status, 400, "not a WebSocket request: {}", r.text());
    // Tuning: allowed, out of limits, not allowed.
    let set = |body: &str| svc.call("POST", &format!("/api/v1/runs/{id}/parameters"), Some(body));
    let r = set(r#"{"optimizer.parameters": {"q_cart_pos": 200.0}}"#);
    assert_eq!(r.status, 200, "{}", r.text());
    let step = r.json()["step"]
        .as_u64()
        .expect("the step it took effect at");
    let r = set(r#"{"optimizer.parameters": {"q_cart_pos": 600.0}}"#);
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(
        r.error().contains("q_cart_pos") && r.error().contains("500"),
        "{}",
        r.error()
    );
    let r = set(r#"{"optimizer.parameters": {"q_swing": 1.0}}"#);
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.error().contains("q_swing"), "{}", r.error());
    // Stop: the live client gets the end, the folder is complete.
    let r = svc.call("POST", &format!("/api/v1/runs/{id}/stop"), Some("{}"));
    assert_eq!(r.status, 200, "{}", r.text());
    let mut ended = false;
    while let Some(m) = next_json(&mut a) {
        if m["type"] == "end" {
            ended = true;
            break;
        }
    }
    assert!(ended, "no end message");
    let done = wait_ended(&svc, &id, 20);
    assert_eq!(done["status"], "finished", "{done}");
    assert!(done["report"]["cycles"].as_u64().unwrap() > step);
    assert_folder_valid(root.path(), &id);
    let events = svc.call("GET", &format!("/api/v1/runs/{id}/files/events.csv"), None);
    assert_eq!(events.status, 200);
    let text = events.text();
    assert!(
        text.starts_with("# rt-runner events.csv layout 2"),
        "{text}"
    );
    let row = text
        .lines()
        .find(|l| l.ends_with(",host") && l.contains("q_cart_pos") && l.contains("200"))
        .unwrap_or_else(|| panic!("no host row for q_cart_pos = 200 in {text}"));
    assert!(row.starts_with(&format!("{step},")), "{row} (step {step})");
    let report = svc.call("GET", &format!("/api/v1/runs/{id}/files/report.html"), None);
    assert_eq!(report.status, 200);
    assert!(report
        .header("content-type")
        .unwrap()
        .starts_with("text/html"));
    // The archive holds the folder.
    let r = svc.call("GET", &format!("/api/v1/runs/{id}/archive"), None);
    assert_eq!(r.status, 200);
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(&r.body[..]));
    let names: Vec<String> = tar
        .entries()
        .unwrap()
        .map(|e| e.unwrap().path().unwrap().display().to_string())
        .collect();
    for f in ["report.json", "trace.csv", "events.csv", "serve.json"] {
        assert!(names.contains(&format!("{id}/{f}")), "{f} not in {names:?}");
    }
    // Once it ended, nothing runs: stop and parameters get 409.
    assert_eq!(
        svc.call("POST", &format!("/api/v1/runs/{id}/stop"), Some("{}"))
            .status,
        409
    );
    assert!(svc.answers());
}

#[test]
fn a_client_that_disconnects_mid_stream() {
    let root = TempDir::new("disconnect");
    crane_run_file(root.path(), "crane-live.toml", 1000, 60_000, false);
    let svc = Service::start(root.path(), &[], None);
    let id = start_run(&svc, "crane-live.toml", "");
    for _ in 0..8 {
        let mut w = ws(svc.port, &format!("/api/v1/runs/{id}/live"), &[]).unwrap();
        assert_eq!(next_json(&mut w).unwrap()["type"], "subscribed");
        assert_eq!(next_json(&mut w).unwrap()["type"], "frame");
        // Gone without a close frame.
        let _ = w.get_mut().shutdown(std::net::Shutdown::Both);
    }
    // The permits came back: as many clients as allowed connect again.
    std::thread::sleep(Duration::from_millis(500));
    let again: Vec<_> = (0..4)
        .map(|_| ws(svc.port, &format!("/api/v1/runs/{id}/live"), &[]).unwrap())
        .collect();
    drop(again);
    assert!(svc.answers());
    assert_eq!(
        svc.call("GET", &format!("/api/v1/runs/{id}"), None).json()["status"],
        "running"
    );
    assert_eq!(
        svc.call("POST", &format!("/api/v1/runs/{id}/stop"), Some("{}"))
            .status,
        200
    );
    assert_eq!(wait_ended(&svc, &id, 20)["status"], "finished");
    assert_folder_valid(root.path(), &id);
}

/// The run of the service: the only child of its keeper, the service's only child.
fn child(svc: &Service) -> i32 {
    let keepers = common::children_of(svc.pid());
    assert_eq!(keepers.len(), 1, "{keepers:?}");
    let runs = common::children_of(keepers[0] as u32);
    assert_eq!(runs.len(), 1, "{runs:?}");
    runs[0]
}

#[test]
fn children_that_crash_hang_or_are_killed() {
    let root = TempDir::new("children");
    crane_run_file(root.path(), "crane-live.toml", 1000, 60_000, false);
    let svc = Service::start(root.path(), &[], None);
    for (sig, what) in [
        (libc::SIGKILL, "killed"),
        (libc::SIGSEGV, "crashed"),
        (libc::SIGSTOP, "hung"),
    ] {
        let id = start_run(&svc, "crane-live.toml", "");
        let pid = child(&svc);
        // SAFETY: kill on a child of the service this test started.
        assert_eq!(unsafe { libc::kill(pid, sig) }, 0);
        if sig == libc::SIGSTOP {
            // A run that hangs does not hold up the service; a stop ends it all the same.
            std::thread::sleep(Duration::from_millis(200));
            let t = std::time::Instant::now();
            assert!(svc.answers());
            assert_eq!(svc.call("GET", "/api/v1/runs", None).status, 200);
            assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
            let r = svc.call("POST", &format!("/api/v1/runs/{id}/stop"), Some("{}"));
            assert_eq!(r.status, 200, "{}", r.text());
        }
        let done = wait_ended(&svc, &id, 30);
        let serve = assert_folder_valid(root.path(), &id);
        assert!(svc.answers(), "after a child that {what}");
        if sig == libc::SIGKILL {
            assert_eq!(done["status"], "failed", "{done}");
            assert_eq!(serve["exit"], "killed by signal 9");
            assert!(root.path().join("runs").join(&id).join("run.log").is_file());
        }
    }
    // And the next run starts.
    let id = start_run(&svc, "crane-live.toml", ", \"steps\": 50");
    assert_eq!(wait_ended(&svc, &id, 30)["status"], "finished");
}

#[test]
fn a_run_file_that_fails_at_start() {
    let root = TempDir::new("badrun");
    std::fs::write(
        root.path().join("bad.toml"),
        "[cycle]\nperiod_us = \"fast\"\n",
    )
    .unwrap();
    let svc = Service::start(root.path(), &[], None);
    let r = svc.call("POST", "/api/v1/runs", Some("{\"run_file\": \"bad.toml\"}"));
    assert_eq!(r.status, 422, "{}", r.text());
    let e = r.error();
    assert!(e.contains("ended at its start (exit status 2)"), "{e}");
    let id = r.json()["id"].as_str().unwrap().to_string();
    assert_folder_valid(root.path(), &id);
    let listed = svc.call("GET", "/api/v1/runs", None).json();
    assert_eq!(listed["runs"][0]["status"], "failed");
    assert!(svc.answers());
}

#[test]
fn when_the_service_dies_its_run_stops_at_a_cycle_boundary() {
    let root = TempDir::new("orphan");
    crane_run_file(root.path(), "crane-live.toml", 1000, 600_000, false);
    let mut svc = Service::start(root.path(), &[], None);
    let id = start_run(&svc, "crane-live.toml", "");
    let run = child(&svc);
    std::thread::sleep(Duration::from_millis(500));
    svc.child.kill().unwrap();
    svc.child.wait().unwrap();
    // PR_SET_PDEATHSIG: the run gets SIGTERM and ends as after Ctrl-C.
    assert!(common::wait_for(20, || !std::path::Path::new(&format!(
        "/proc/{run}"
    ))
    .exists()
        || std::fs::read_to_string(format!("/proc/{run}/stat"))
            .is_ok_and(|s| s.contains(") Z "))));
    let rep: Value = serde_json::from_slice(
        &std::fs::read(root.path().join("runs").join(&id).join("report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(rep["stop_reason"], "signal", "{rep}");
    assert!(rep["cycles"].as_u64().unwrap() > 0);
}
