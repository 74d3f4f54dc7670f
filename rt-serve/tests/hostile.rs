//! The service under hostile clients, without a run: tokens, paths, malformed requests,
//! limits, many clients, slow clients. After each, the service still answers.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use common::{http, raw, Service, TempDir};

const TOKEN: &str = "s3cret-token-of-the-test";

/// Every endpoint (method, path) of the API but /health.
const ENDPOINTS: &[(&str, &str)] = &[
    ("GET", "/api/v1/target"),
    ("GET", "/api/v1/runs"),
    ("POST", "/api/v1/runs"),
    ("GET", "/api/v1/runfiles"),
    ("GET", "/api/v1/runs/some-run"),
    ("POST", "/api/v1/runs/some-run/stop"),
    ("POST", "/api/v1/runs/some-run/parameters"),
    ("GET", "/api/v1/runs/some-run/files/report.json"),
    ("GET", "/api/v1/runs/some-run/archive"),
    ("GET", "/api/v1/runs/some-run/live"),
    ("POST", "/api/v1/tickets"),
    ("POST", "/api/v1/bundles"),
];

#[test]
fn every_endpoint_needs_the_token() {
    let root = TempDir::new("tokens");
    let svc = Service::start(root.path(), &["--allow-upload"], Some(TOKEN));
    for &(method, path) in ENDPOINTS {
        let ct = if path.ends_with("bundles") {
            "application/gzip"
        } else {
            "application/json"
        };
        for auth in [
            None,
            Some("Bearer wrong"),
            Some("Bearer s3cret-token-of-the-tes"),
            Some(TOKEN),
        ] {
            let mut h = vec![("Content-Type", ct)];
            let value;
            if let Some(a) = auth {
                value = if a == TOKEN {
                    format!("Bearer {TOKEN}")
                } else {
                    a.to_string()
                };
                h.push(("Authorization", value.as_str()));
            }
            let r = http(svc.port, method, path, &h, b"{}");
            if auth == Some(TOKEN) {
                assert_ne!(
                    r.status,
                    401,
                    "{method} {path} with the token: {}",
                    r.text()
                );
            } else {
                assert_eq!(r.status, 401, "{method} {path} with {auth:?}: {}", r.text());
                assert!(
                    !r.text().contains(TOKEN),
                    "the token in an answer: {}",
                    r.text()
                );
            }
        }
    }
    // /health and the console's own files need none.
    for path in ["/api/v1/health", "/", "/console.js", "/console.css"] {
        assert_eq!(http(svc.port, "GET", path, &[], b"").status, 200, "{path}");
    }
    // A view ticket that does not exist reads nothing.
    assert_eq!(
        http(svc.port, "GET", "/api/v1/view/0123/report.html", &[], b"").status,
        401
    );
    assert!(!svc.stderr.lock().unwrap().contains(TOKEN));
    assert!(svc.answers());
}

#[test]
fn non_loopback_listen_without_token_is_refused() {
    let root = TempDir::new("listen");
    let out = std::process::Command::new(common::rt_runner())
        .args(["serve", "--listen", "0.0.0.0:0", "--root"])
        .arg(root.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--token-file is required"), "{err}");
}

#[test]
fn malformed_requests_get_one_line() {
    let root = TempDir::new("malformed");
    let svc = Service::start(root.path(), &["--max-body-bytes", "1000"], None);
    let json = [("Content-Type", "application/json")];
    for (body, says) in [
        (&b"{"[..], "request body"),
        (b"[]", "request body"),
        (b"{\"run_file\": 7}", "invalid type"),
        (
            b"{\"run_file\": \"a.toml\", \"color\": \"red\"}",
            "unknown field `color`",
        ),
        (
            b"{\"run_file\": \"a.toml\", \"steps\": \"ten\"}",
            "invalid type",
        ),
        (b"\xff\xfe", "request body"),
        (b"{\"run_file\": \"a\\u0000b.toml\"}", "NUL"),
    ] {
        let r = http(svc.port, "POST", "/api/v1/runs", &json, body);
        assert_eq!(
            r.status,
            400,
            "{:?}: {}",
            String::from_utf8_lossy(body),
            r.text()
        );
        let e = r.error();
        assert!(e.contains(says), "{e}");
        assert!(!e.contains('\n'));
    }
    let r = http(
        svc.port,
        "POST",
        "/api/v1/runs/x/parameters",
        &json,
        br#"{"optimizer.parameters": {"q": "high"}}"#,
    );
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(r.error().contains("expected a number"));
    // A form of another site cannot post: only application/json changes state.
    for ct in [
        "text/plain",
        "application/x-www-form-urlencoded",
        "multipart/form-data",
    ] {
        let r = http(
            svc.port,
            "POST",
            "/api/v1/runs",
            &[("Content-Type", ct)],
            b"{\"run_file\":\"a.toml\"}",
        );
        assert_eq!(r.status, 415, "{ct}");
    }
    let r = http(svc.port, "POST", "/api/v1/runs/x/stop", &[], b"");
    assert_eq!(r.status, 415);
    // Too large a body, too large a head, not HTTP at all.
    let r = http(svc.port, "POST", "/api/v1/runs", &json, &[b' '; 5000]);
    assert_eq!(r.status, 413, "{}", r.text());
    let big = "x".repeat(20_000);
    let r = http(
        svc.port,
        "GET",
        "/api/v1/health",
        &[("X-Big", big.as_str())],
        b"",
    );
    assert_eq!(r.status, 431, "{}", r.head);
    let r = raw(svc.port, b"HELLO THERE\r\n\r\n");
    assert_eq!(r.status, 400, "{}", r.head);
    let r = raw(
        svc.port,
        b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: -4\r\n\r\n",
    );
    assert_eq!(r.status, 400, "{}", r.head);
    // Unknown endpoints and methods.
    assert_eq!(
        http(svc.port, "GET", "/api/v1/nothing", &[], b"").status,
        404
    );
    assert_eq!(
        http(svc.port, "DELETE", "/api/v1/runs", &[], b"").status,
        405
    );
    // No CORS headers, even when asked.
    let r = http(
        svc.port,
        "GET",
        "/api/v1/runs",
        &[("Origin", "http://evil.example")],
        b"",
    );
    assert!(
        !r.head.to_ascii_lowercase().contains("access-control-"),
        "{}",
        r.head
    );
    let r = http(
        svc.port,
        "OPTIONS",
        "/api/v1/runs",
        &[
            ("Origin", "http://evil.example"),
            ("Access-Control-Request-Method", "POST"),
        ],
        b"",
    );
    assert!(
        !r.head.to_ascii_lowercase().contains("access-control-"),
        "{}",
        r.head
    );
    // Without a token, only loopback names in Host (a DNS-rebinding page sends its own).
    let r = raw(
        svc.port,
        b"GET /api/v1/runs HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(r.status, 403);
    assert!(svc.answers());
}

#[test]
fn paths_stay_in_the_root() {
    let root = TempDir::new("paths");
    let outside = TempDir::new("outside");
    std::fs::write(outside.path().join("secret.toml"), "[plugins]\n").unwrap();
    std::fs::write(outside.path().join("secret.txt"), "secret").unwrap();
    std::os::unix::fs::symlink(
        outside.path().join("secret.toml"),
        root.path().join("link.toml"),
    )
    .unwrap();
    let svc = Service::start(root.path(), &[], None);
    let run = root.path().join("runs/20260101-000000-old");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("report.json"), "{\"cycles\": 3}").unwrap();
    std::os::unix::fs::symlink(outside.path().join("secret.txt"), run.join("leak.txt")).unwrap();
    for f in [
        "../secret.toml",
        "/etc/passwd",
        "a/../../secret.toml",
        "link.toml",
        "runs/../../x.toml",
        "a\\u0000.toml",
    ] {
        let r = svc.call(
            "POST",
            "/api/v1/runs",
            Some(&format!("{{\"run_file\": \"{f}\"}}")),
        );
        assert!(
            matches!(r.status, 400 | 403 | 404),
            "{f}: {} {}",
            r.status,
            r.text()
        );
        assert!(!r.text().contains("secret\""), "{f}");
    }
    let r = svc.call(
        "POST",
        "/api/v1/runs",
        Some("{\"run_file\": \"link.toml\"}"),
    );
    assert!(r.error().contains("leads out of the root"), "{}", r.text());
    assert_eq!(
        svc.call(
            "GET",
            "/api/v1/runs/20260101-000000-old/files/report.json",
            None
        )
        .status,
        200
    );
    for name in [
        "..%2F..%2Fetc%2Fpasswd",
        "%2e%2e",
        "..",
        "leak.txt",
        "%00",
        "report.json%00.txt",
        ".hidden",
    ] {
        let r = svc.call(
            "GET",
            &format!("/api/v1/runs/20260101-000000-old/files/{name}"),
            None,
        );
        assert!(
            matches!(r.status, 400 | 403 | 404),
            "{name}: {} {}",
            r.status,
            r.text()
        );
        assert!(!r.text().contains("secret"), "{name}: {}", r.text());
    }
    for id in ["..", "%2e%2e", "..%2Fx", ".x"] {
        let r = svc.call("GET", &format!("/api/v1/runs/{id}/files/report.json"), None);
        assert!(matches!(r.status, 400 | 404), "{id}: {}", r.status);
    }
    // The archive does not follow the link out of the folder either.
    let r = svc.call("GET", "/api/v1/runs/20260101-000000-old/archive", None);
    assert_eq!(r.status, 200);
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(&r.body[..]));
    for e in tar.entries().unwrap() {
        let e = e.unwrap();
        let mut s = String::new();
        let kind = e.header().entry_type();
        let _ = { e }.read_to_string(&mut s);
        assert!(
            !s.contains("secret"),
            "the archive carried the file outside ({kind:?})"
        );
    }
    assert!(svc.answers());
}

/// A tar.gz with entries written raw (tar's own setters refuse `..` and absolute names).
fn tar_gz(entries: &[(&str, tar::EntryType, &[u8])]) -> Vec<u8> {
    let mut t = tar::Builder::new(flate2::write::GzEncoder::new(
        Vec::new(),
        flate2::Compression::fast(),
    ));
    for (name, kind, data) in entries {
        let mut h = tar::Header::new_old();
        h.as_old_mut().name[..name.len()].copy_from_slice(name.as_bytes());
        h.set_size(data.len() as u64);
        h.set_entry_type(*kind);
        h.set_mode(0o644);
        if *kind == tar::EntryType::Symlink {
            h.set_link_name("/etc").unwrap();
        }
        h.set_cksum();
        t.append(&h, *data).unwrap();
    }
    t.into_inner().unwrap().finish().unwrap()
}

#[test]
fn bundles_stay_in_their_folder() {
    let root = TempDir::new("bundles");
    let off = Service::start(root.path(), &[], Some(TOKEN));
    let auth = format!("Bearer {TOKEN}");
    let gz = [
        ("Content-Type", "application/gzip"),
        ("Authorization", auth.as_str()),
    ];
    let ok = tar_gz(&[
        (
            "bundle.json",
            tar::EntryType::Regular,
            b"{\"run_file\": \"run.toml\"}",
        ),
        (
            "run.toml",
            tar::EntryType::Regular,
            b"[plugins]\nmodel = \"lib/m.so\"\n",
        ),
        ("lib/m.so", tar::EntryType::Regular, b"not really"),
    ]);
    let r = http(off.port, "POST", "/api/v1/bundles", &gz, &ok);
    assert_eq!(r.status, 403, "uploads need --allow-upload: {}", r.text());
    drop(off);
    let svc = Service::start(
        root.path(),
        &["--allow-upload", "--max-bundle-entries", "8"],
        Some(TOKEN),
    );
    let r = http(svc.port, "POST", "/api/v1/bundles", &gz, &ok);
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_str().unwrap().to_string();
    assert!(root
        .path()
        .join("bundles")
        .join(&id)
        .join("lib/m.so")
        .is_file());
    let many: Vec<(&str, tar::EntryType, &[u8])> = (0..9)
        .map(|_| ("d", tar::EntryType::Directory, &b""[..]))
        .collect();
    let bad: Vec<(Vec<u8>, &str)> = vec![
        (
            tar_gz(&[("../evil.txt", tar::EntryType::Regular, b"x")]),
            "`..`",
        ),
        (
            tar_gz(&[("/tmp/evil.txt", tar::EntryType::Regular, b"x")]),
            "absolute",
        ),
        (
            tar_gz(&[("etc", tar::EntryType::Symlink, b"")]),
            "symbolic link",
        ),
        (tar_gz(&[("null", tar::EntryType::Char, b"")]), "device"),
        (
            tar_gz(&[(
                "bundle.json",
                tar::EntryType::Regular,
                b"{\"run_file\": \"../x.toml\"}",
            )]),
            "`..`",
        ),
        (
            tar_gz(&[
                (
                    "bundle.json",
                    tar::EntryType::Regular,
                    b"{\"run_file\": \"run.toml\"}",
                ),
                (
                    "run.toml",
                    tar::EntryType::Regular,
                    b"[plugins]\nmodel = \"/usr/lib/libm.so\"\n",
                ),
            ]),
            "plugins.model",
        ),
        (
            tar_gz(&[
                (
                    "bundle.json",
                    tar::EntryType::Regular,
                    b"{\"run_file\": \"run.toml\"}",
                ),
                (
                    "run.toml",
                    tar::EntryType::Regular,
                    b"[plugins]\nmodel = \"lib/missing.so\"\n",
                ),
            ]),
            "lacks lib/missing.so",
        ),
        (tar_gz(&many), "more than 8 entries"),
        (b"not a tar.gz at all".to_vec(), "not a tar.gz"),
    ];
    for (data, says) in bad {
        let r = http(svc.port, "POST", "/api/v1/bundles", &gz, &data);
        assert_eq!(r.status, 400, "{says}: {}", r.text());
        assert!(r.error().contains(says), "{says}: {}", r.error());
    }
    assert!(!root.path().join("evil.txt").exists());
    assert!(!std::path::Path::new("/tmp/evil.txt").exists());
    let left: Vec<_> = std::fs::read_dir(root.path().join("bundles"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "refused bundles left folders: {left:?}");
    // A bundle id from a client is a name, not a path.
    let r = svc.call("POST", "/api/v1/runs", Some("{\"bundle\": \"../runs\"}"));
    assert_eq!(r.status, 400, "{}", r.text());
    assert!(svc.answers());
}

#[test]
fn a_hundred_clients_at_once() {
    let root = TempDir::new("hundred");
    let svc = Service::start(root.path(), &[], Some(TOKEN));
    let port = svc.port;
    let barrier = std::sync::Arc::new(std::sync::Barrier::new(100));
    let threads: Vec<_> = (0..100)
        .map(|i| {
            let b = barrier.clone();
            std::thread::spawn(move || {
                b.wait();
                let auth = format!("Bearer {TOKEN}");
                let path = if i % 2 == 0 {
                    "/api/v1/runs"
                } else {
                    "/api/v1/health"
                };
                http(port, "GET", path, &[("Authorization", auth.as_str())], b"").status
            })
        })
        .collect();
    let statuses: Vec<u16> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    assert!(statuses.iter().all(|&s| s == 200), "{statuses:?}");
    drop(svc);
    // With fewer connections allowed, the ones over the limit get 503, and it recovers.
    let svc = Service::start(root.path(), &["--max-connections", "4"], None);
    let held: Vec<TcpStream> = (0..4)
        .map(|_| TcpStream::connect(("127.0.0.1", svc.port)).unwrap())
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let r = http(svc.port, "GET", "/api/v1/health", &[], b"");
    assert_eq!(r.status, 503, "{}", r.head);
    drop(held);
    assert!(common::wait_for(5, || svc.answers()));
}

#[test]
fn a_slowloris_client_is_dropped() {
    let root = TempDir::new("slowloris");
    let svc = Service::start(root.path(), &["--header-timeout-ms", "700"], None);
    let mut s = TcpStream::connect(("127.0.0.1", svc.port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let t = Instant::now();
    s.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        .unwrap();
    // A header byte now and then, never the end of the head.
    let mut closed = false;
    for _ in 0..40 {
        std::thread::sleep(Duration::from_millis(100));
        if s.write_all(b"X-A: b\r\n").is_err() {
            closed = true;
            break;
        }
        let mut buf = [0u8; 256];
        s.set_nonblocking(true).unwrap();
        let n = s.read(&mut buf);
        s.set_nonblocking(false).unwrap();
        if n.is_ok() {
            closed = true;
            break;
        }
    }
    assert!(closed, "the slow client was not dropped within 4 s");
    assert!(t.elapsed() < Duration::from_secs(4));
    assert!(svc.answers());
}
