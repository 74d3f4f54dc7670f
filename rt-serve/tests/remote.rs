//! `rt-runner remote` against a real service: every subcommand, its failures (one line
//! naming the URL, exit 1; usage exit 2), bundles, and HTTPS with a certificate made here.

mod common;

use std::process::{Command, Output};

use common::{crane_run_file, rt_runner, wait_ended, Service, TempDir};

const TOKEN: &str = "remote-test-token";

fn remote(url: &str, args: &[&str], token: Option<&str>) -> Output {
    let mut c = Command::new(rt_runner());
    c.arg("remote")
        .arg(url)
        .args(args)
        .env_remove("RT_RUNNER_TOKEN");
    if let Some(t) = token {
        c.env("RT_RUNNER_TOKEN", t);
    }
    c.output().unwrap()
}

fn stdout(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Exit 1 (or `code`) and one line on stderr; the line.
fn failure(o: &Output, code: i32) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(code), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

#[test]
fn every_subcommand() {
    let root = TempDir::new("remote");
    crane_run_file(root.path(), "crane-live.toml", 1000, 60_000, false);
    let svc = Service::start(root.path(), &[], Some(TOKEN));
    let url = svc.url.as_str();
    let tok = Some(TOKEN);

    let s = stdout(&remote(url, &["status"], tok));
    assert!(
        s.contains("target ")
            && s.contains("doctor: ")
            && s.contains("run: none")
            && s.contains("uploads: off"),
        "{s}"
    );

    // Failures: wrong token, nothing listening, bad arguments.
    let e = failure(&remote(url, &["status"], Some("nope")), 1);
    assert!(e.contains(&format!("{url}/api/v1/target: HTTP 401")), "{e}");
    let e = failure(&remote(url, &["runs"], None), 1);
    assert!(e.contains("HTTP 401") && e.contains("missing token"), "{e}");
    let dead = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://127.0.0.1:{}", l.local_addr().unwrap().port())
    };
    let e = failure(&remote(&dead, &["status"], tok), 1);
    assert!(e.contains(&dead), "{e}");
    // clap's usage error (several lines, as for every subcommand), exit 2.
    assert_eq!(
        remote(url, &["set", "some-run"], tok).status.code(),
        Some(2)
    );
    failure(&remote("ftp://x", &["status"], tok), 2);
    let e = failure(&remote(url, &["set", "some-run", "q_cart_pos"], tok), 2);
    assert!(e.contains("NAME=VALUE"), "{e}");

    // start (a path under the target's root), watch, set, stop, runs, fetch.
    let s = stdout(&remote(url, &["start", "crane-live.toml"], tok));
    let id = s
        .trim()
        .strip_prefix("started ")
        .unwrap_or_else(|| panic!("{s}"))
        .to_string();
    let e = failure(&remote(url, &["start", "crane-live.toml"], tok), 1);
    assert!(e.contains("HTTP 409") && e.contains(&id), "{e}");
    let e = failure(
        &remote(url, &["set", &id, "optimizer.parameters.q_swing=3"], tok),
        1,
    );
    assert!(e.contains("HTTP 422") && e.contains("q_swing"), "{e}");
    let s = stdout(&remote(url, &["runs"], tok));
    assert!(
        s.lines().nth(1).unwrap().starts_with(&id) && s.contains("running"),
        "{s}"
    );
    let watcher = {
        let mut c = Command::new(rt_runner());
        c.args(["remote", url, "watch", &id])
            .env("RT_RUNNER_TOKEN", TOKEN);
        c.stdout(std::process::Stdio::piped()).spawn().unwrap()
    };
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let s = stdout(&remote(url, &["stop", &id], tok));
    assert_eq!(s.trim(), format!("stopping {id}"));
    let w = watcher.wait_with_output().unwrap();
    let w = stdout(&w);
    let lines: Vec<&str> = w.lines().collect();
    assert!(lines.len() >= 2, "{w}");
    assert!(lines[0].starts_with(&format!("{id}: step ")), "{w}");
    assert!(
        lines.last().unwrap().contains("finished (signal)")
            || lines.last().unwrap().contains("finished ("),
        "{w}"
    );
    wait_ended(&svc, &id, 20);
    let out = TempDir::new("fetched");
    let s = stdout(&remote(
        url,
        &["fetch", &id, "--out", out.path().to_str().unwrap()],
        tok,
    ));
    assert_eq!(s.trim(), out.path().join(&id).display().to_string());
    for f in ["report.json", "trace.csv", "serve.json", "report.html"] {
        assert!(out.path().join(&id).join(f).is_file(), "{f}");
    }
    let e = failure(
        &remote(
            url,
            &["fetch", &id, "--out", out.path().to_str().unwrap()],
            tok,
        ),
        1,
    );
    assert!(e.contains("exists already"), "{e}");
    let e = failure(&remote(url, &["fetch", "no-such-run"], tok), 1);
    assert!(e.contains("HTTP 404"), "{e}");

    // start --watch of a short run: the watch ends with the run.
    let s = stdout(&remote(
        url,
        &["start", "crane-live.toml", "--steps", "300", "--watch"],
        tok,
    ));
    assert!(
        s.lines()
            .last()
            .unwrap()
            .contains(": finished (steps), cycles 300"),
        "{s}"
    );
}

#[test]
fn a_local_run_file_goes_up_as_a_bundle() {
    let root = TempDir::new("bundle-root");
    let host = TempDir::new("bundle-host");
    let file = crane_run_file(host.path(), "crane.toml", 1000, 200, false);
    let svc = Service::start(root.path(), &["--allow-upload"], Some(TOKEN));
    let s = stdout(&remote(
        &svc.url,
        &["start", file.to_str().unwrap(), "--watch"],
        Some(TOKEN),
    ));
    assert!(
        s.lines()
            .next()
            .unwrap()
            .ends_with("(uploaded as a bundle)"),
        "{s}"
    );
    assert!(
        s.lines()
            .last()
            .unwrap()
            .contains(": finished (steps), cycles 200"),
        "{s}"
    );
    let bundles: Vec<_> = std::fs::read_dir(root.path().join("bundles"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(bundles.len(), 1);
    assert!(bundles[0].join("lib/libcrane_mpc.so").is_file());
    let run_toml = std::fs::read_to_string(bundles[0].join("run.toml")).unwrap();
    assert!(run_toml.contains("\"lib/libcrane_mpc.so\""), "{run_toml}");
    assert!(
        !run_toml.contains(host.path().to_str().unwrap()),
        "{run_toml}"
    );
    let runs = svc.call("GET", "/api/v1/runs", None).json();
    assert!(
        runs["runs"][0]["run_file"]
            .as_str()
            .unwrap()
            .starts_with("bundles/"),
        "{runs}"
    );
}

#[test]
fn https_with_a_certificate_of_its_own() {
    let root = TempDir::new("tls");
    let ck = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).unwrap();
    let cert = root.path().join("cert.pem");
    let key = root.path().join("key.pem");
    std::fs::write(&cert, ck.cert.pem()).unwrap();
    std::fs::write(&key, ck.key_pair.serialize_pem()).unwrap();
    let svc = Service::start(
        root.path(),
        &[
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ],
        Some(TOKEN),
    );
    assert!(svc.url.starts_with("https://"), "{}", svc.url);
    let url = format!("https://localhost:{}", svc.port);
    let s = stdout(&remote(
        &url,
        &["status", "--ca-file", cert.to_str().unwrap()],
        Some(TOKEN),
    ));
    assert!(s.starts_with("target "), "{s}");
    let e = failure(&remote(&url, &["status"], Some(TOKEN)), 1);
    assert!(
        e.contains(&url) && e.to_lowercase().contains("certificate"),
        "{e}"
    );
    // Plain HTTP to the TLS port gets nothing; the service still answers over TLS.
    let r = common::http(svc.port, "GET", "/api/v1/health", &[], b"");
    assert_ne!(r.status, 200);
    stdout(&remote(
        &url,
        &["runs", "--ca-file", cert.to_str().unwrap()],
        Some(TOKEN),
    ));
    // A key that does not belong: refused at start, one line, exit 2.
    std::fs::write(
        &key,
        "-----BEGIN PRIVATE KEY-----\nAAAA\n-----END PRIVATE KEY-----\n",
    )
    .unwrap();
    let o = Command::new(rt_runner())
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--root",
            root.path().to_str().unwrap(),
        ])
        .args([
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let e = failure(&o, 2);
    assert!(e.contains("--tls"), "{e}");
}
