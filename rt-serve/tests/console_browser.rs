//! The console in a real headless Chromium, driven through chromedriver (WebDriver): it
//! asks for the token, starts the crane at 1 kHz, draws the live scopes, tunes a parameter
//! (found as a `host` row of events.csv), stops the run and opens its report.
//!
//! Without chromium and chromedriver it says "skipped: no chromium". With
//! `RT_SERVE_SCREENSHOT=FILE` it saves a screenshot of the live view there (the docs' is
//! `docs/src/img/console.png`).

mod common;

use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{crane_run_file, wait_ended, Service, TempDir};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};

const TOKEN: &str = "browser-test-token";

fn find(cmd: &str) -> Option<std::path::PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(cmd))
            .find(|p| p.is_file())
    })
}

/// chromedriver in a process group of its own, with the browser it starts: the whole group
/// is ended when dropped.
struct Driver(Child);

impl Drop for Driver {
    fn drop(&mut self) {
        let group = -(self.0.id() as i32);
        // SAFETY: kill on the process group of a child this test started.
        unsafe { libc::kill(group, libc::SIGTERM) };
        std::thread::sleep(Duration::from_millis(300));
        // SAFETY: as above.
        unsafe { libc::kill(group, libc::SIGKILL) };
        let _ = self.0.wait();
    }
}

async fn state(c: &Client, key: &str) -> Value {
    c.execute(
        &format!("return window.consoleState ? window.consoleState.{key} : null;"),
        vec![],
    )
    .await
    .unwrap()
}

async fn wait_state(c: &Client, secs: u64, what: &str, check: &str) -> Value {
    let t = Instant::now();
    loop {
        let v = state(c, check).await;
        if test_value(what, &v) {
            return v;
        }
        if t.elapsed() > Duration::from_secs(secs) {
            let errors = state(c, "errors").await;
            panic!("{what}: consoleState.{check} = {v} after {secs} s (errors: {errors})");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn test_value(what: &str, v: &Value) -> bool {
    match what {
        "20 frames drawn" => v.as_u64().is_some_and(|n| n >= 20),
        "a change took effect" => v.is_u64(),
        _ => !v.is_null(),
    }
}

#[test]
fn the_console_runs_tunes_and_stops_the_crane() {
    let (Some(chromium), Some(chromedriver)) = (find("chromium"), find("chromedriver")) else {
        eprintln!("skipped: no chromium");
        return;
    };
    let root = TempDir::new("browser");
    crane_run_file(root.path(), "crane-live.toml", 1000, 120_000, true);
    let svc = Service::start(root.path(), &[], Some(TOKEN));
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let _driver = Driver(
        std::os::unix::process::CommandExt::process_group(
            Command::new(chromedriver).arg(format!("--port={port}")),
            0,
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap(),
    );
    assert!(common::wait_for(20, || std::net::TcpStream::connect((
        "127.0.0.1",
        port
    ))
    .is_ok()));
    let profile = TempDir::new("chromium-profile");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut caps = serde_json::Map::new();
        caps.insert(
            "goog:chromeOptions".to_string(),
            json!({
                "binary": chromium,
                "args": [
                    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync", "--no-first-run",
                    "--window-size=1400,1100",
                    format!("--user-data-dir={}", profile.path().display()),
                ],
            }),
        );
        let c = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(caps)
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
            .expect("chromedriver session");
        let result = drive(&c, &svc, root.path()).await;
        let _ = c.close().await;
        result
    });
}

async fn drive(c: &Client, svc: &Service, root: &std::path::Path) {
    let t0 = Instant::now();
    c.goto(&format!("{}/", svc.url)).await.unwrap();
    // The page asks for the token (the API answered 401) and keeps it for the tab.
    let input = c
        .wait()
        .for_element(Locator::Id("token-input"))
        .await
        .unwrap();
    let t = Instant::now();
    while !input.is_displayed().await.unwrap() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the token form did not show"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    input.send_keys(TOKEN).await.unwrap();
    c.find(Locator::Id("token-save"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    // The start form lists the run files under the root.
    let option = c
        .wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css("#start-file option[value='crane-live.toml']"))
        .await
        .expect("crane-live.toml in the start form");
    option.click().await.unwrap();
    c.find(Locator::Id("start-button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_state(c, 30, "20 frames drawn", "framesDrawn").await;
    let id = state(c, "runId").await.as_str().unwrap().to_string();
    eprintln!("{:?}: 20 frames drawn", t0.elapsed());
    if let Some(path) = std::env::var_os("RT_SERVE_SCREENSHOT") {
        tokio::time::sleep(Duration::from_secs(4)).await;
        let png = c.screenshot().await.unwrap();
        std::fs::write(&path, png).unwrap();
    }
    // Tune through the page's control.
    let row = "#tuning .param[data-name='optimizer.parameters.q_cart_pos']";
    // The controls are built from the run's own answer, which may come after the frames.
    let num = c
        .wait()
        .at_most(Duration::from_secs(10))
        .for_element(Locator::Css(&format!("{row} input[type=number]")))
        .await
        .expect("a control for q_cart_pos");
    assert_eq!(num.attr("max").await.unwrap().as_deref(), Some("500"));
    eprintln!("{:?}: tuning", t0.elapsed());
    // Type into the control as a user would (the value, then its input event).
    c.execute(
        "const e = arguments[0]; e.value = '123'; e.dispatchEvent(new Event('input', {bubbles: true}));",
        vec![serde_json::to_value(&num).unwrap()],
    )
    .await
    .unwrap();
    c.find(Locator::Css(&format!("{row} button.apply")))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let step = wait_state(c, 10, "a change took effect", "lastChangeStep")
        .await
        .as_u64()
        .unwrap();
    let shown = c
        .find(Locator::Css(&format!("{row} .took")))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(shown, format!("= 123 at step {step}"));
    eprintln!("{:?}: tuned at step {step}", t0.elapsed());
    // Stop with the button; the folder has the host row.
    c.find(Locator::Id("stop-button"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let done = wait_ended(svc, &id, 20);
    assert_eq!(done["status"], "finished", "{done}");
    let events = std::fs::read_to_string(root.join("runs").join(&id).join("events.csv")).unwrap();
    let row = events
        .lines()
        .find(|l| l.ends_with(",host") && l.contains("q_cart_pos") && l.contains("123"))
        .unwrap_or_else(|| panic!("no host row for q_cart_pos = 123 in {events}"));
    assert!(row.starts_with(&format!("{step},")), "{row} (step {step})");
    // Open the report from the run list: a new tab through a view ticket, its images too.
    let before = c.windows().await.unwrap();
    let css = format!("#runs-body tr[data-id='{id}'] a.report-link");
    let t = Instant::now();
    // The list is redrawn when a run's figures change: find the link again if it went stale.
    loop {
        let clicked = match c.find(Locator::Css(&css)).await {
            Ok(link) => link.click().await.is_ok(),
            Err(_) => false,
        };
        if clicked {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(15),
            "no report link for the run"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    eprintln!("{:?}: report link clicked", t0.elapsed());
    let t = Instant::now();
    let new = loop {
        let now = c.windows().await.unwrap();
        if let Some(w) = now.into_iter().find(|w| !before.contains(w)) {
            break w;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "no report tab");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    c.switch_to_window(new).await.unwrap();
    eprintln!("{:?}: report tab", t0.elapsed());
    let t = Instant::now();
    loop {
        let loaded = c
            .execute(
                "const i = document.querySelector(\"img[src='latency.svg']\"); return i ? (i.complete && i.naturalWidth > 0) : false;",
                vec![],
            )
            .await
            .unwrap();
        if loaded == Value::Bool(true) {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the report's latency.svg did not load"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let url = c.current_url().await.unwrap();
    assert!(
        url.path().starts_with("/api/v1/view/") && url.path().ends_with("/report.html"),
        "{url}"
    );
}
