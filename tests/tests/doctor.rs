//! `rt-runner doctor` (issue 9, item 6) on the fixture trees of `tests/fixtures/doctor`, which
//! take every check through its branches without changing this machine, and on this machine.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{is_root, output_of, rt_runner_command, JsonExt, PublicCopies, Run};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/doctor")
        .join(name)
}

/// `rt-runner doctor --json --root <fixture> ARGS` with a 10 ms steal sample.
fn doctor_json(root: &Path, args: &[&str]) -> (Run, Value) {
    let mut argv = vec!["doctor", "--json", "--sample-ms", "10", "--root"];
    let root_arg = root.display().to_string();
    argv.push(&root_arg);
    argv.extend(args);
    let r = output_of(rt_runner_command(), &argv);
    let v: Value = serde_json::from_str(&r.stdout)
        .unwrap_or_else(|e| panic!("doctor --json is not JSON ({e}):\n{}", r.show()));
    (r, v)
}

fn check<'a>(v: &'a Value, name: &str) -> &'a Value {
    v.member("checks")
        .arr()
        .iter()
        .find(|c| c.member("name").str() == name)
        .unwrap_or_else(|| panic!("no check {name:?} in {v}"))
}

/// Each `(check, status, words of what it read)`; a fix for every `warn` and `fail`, none
/// for `ok` and `n/a`; the files read are under the fixture root.
#[track_caller]
fn expect(v: &Value, root: &Path, want: &[(&str, &str, &str)]) {
    for (name, status, words) in want {
        let c = check(v, name);
        assert_eq!(c.member("status").str(), *status, "{name}: {c}");
        assert!(
            c.member("read").str().contains(words),
            "{name}: {words:?} not in {c}"
        );
        let has_fix = !c.member("fix").is_null();
        assert_eq!(
            has_fix,
            *status == "warn" || *status == "fail",
            "{name}: {c}"
        );
        for f in c.member("from").arr() {
            assert!(
                f.str().starts_with(&root.display().to_string()),
                "{name} read {f} outside the root"
            );
        }
    }
}

#[test]
fn a_tuned_rt_machine_is_ready() {
    let root = fixture("ready");
    let (r, v) = doctor_json(&root, &[]);
    assert_eq!(r.code, Some(0), "{}", r.show());
    assert_eq!(v.member("cpu").count(), 3, "the last online CPU by default");
    expect(
        &v,
        &root,
        &[
            ("preemption", "ok", "PREEMPT_RT"),
            ("clocksource", "ok", "tsc"),
            ("rt throttling", "ok", "off"),
            ("cpu isolation", "ok", "isolcpus, nohz_full and rcu_nocbs"),
            ("smt siblings", "ok", "its core to itself"),
            ("irq affinity", "ok", "no device IRQ"),
            ("cpufreq governor", "ok", "performance"),
            ("c-states", "ok", "is writable"),
            ("transparent hugepages", "ok", "never"),
            ("memlock limit", "ok", "CAP_IPC_LOCK lifts it"),
            ("rtprio limit", "ok", "CAP_SYS_NICE lifts it"),
            (
                "capabilities",
                "ok",
                "CAP_SYS_NICE and CAP_IPC_LOCK effective",
            ),
            ("virtualization", "ok", "no hypervisor flag"),
        ],
    );
    assert_eq!(v.member("checks").arr().len(), 13);
    assert_eq!(v["verdict"]["status"], "ok");
    assert_eq!(v["verdict"]["text"], "ready for a control cycle on CPU 3");
    // The deepest state is disabled: the one before it counts.
    assert_eq!(
        check(&v, "c-states")["values"]["deepest_exit_latency_us"],
        1
    );
}

#[test]
fn a_stock_vm_for_an_unprivileged_user_is_not_ready() {
    let root = fixture("stock-vm");
    let (r, v) = doctor_json(&root, &["--cpu", "1"]);
    assert_eq!(r.code, Some(1), "not ready: status 1\n{}", r.show());
    expect(
        &v,
        &root,
        &[
            // preempt= after "--" is init's argument, not the kernel's.
            ("preemption", "warn", "PREEMPT_DYNAMIC, mode not known"),
            ("clocksource", "warn", "hpet (no vDSO"),
            ("rt throttling", "ok", "950000 of every 1000000 us"),
            (
                "cpu isolation",
                "warn",
                "not in isolcpus, nohz_full, rcu_nocbs",
            ),
            ("smt siblings", "warn", "shares its core with CPU 3"),
            (
                "irq affinity",
                "warn",
                "2 IRQs may interrupt CPU 1: 24 (ahci",
            ),
            ("cpufreq governor", "warn", "powersave"),
            ("c-states", "warn", "exit latency 100 us"),
            ("transparent hugepages", "warn", "always"),
            ("memlock limit", "fail", "soft 8 MiB, hard 8 MiB"),
            ("rtprio limit", "fail", "no SCHED_FIFO at all"),
            ("capabilities", "fail", "no CAP_SYS_NICE, CAP_IPC_LOCK"),
            ("virtualization", "warn", "vendor QEMU"),
        ],
    );
    assert!(check(&v, "clocksource")["fix"]
        .str()
        .contains("echo kvm-clock >"));
    assert!(check(&v, "capabilities")["fix"]
        .str()
        .contains("setcap cap_sys_nice,cap_ipc_lock+ep"));
    assert!(check(&v, "cpu isolation")["fix"]
        .str()
        .contains("isolcpus=1 nohz_full=1 rcu_nocbs=1"));
    assert_eq!(
        check(&v, "irq affinity")["values"]["irqs"],
        serde_json::json!([24, 25])
    );
    let virt = check(&v, "virtualization");
    assert_eq!(virt["values"]["steal_ms_since_boot"], 4800);
    assert_eq!(virt["values"]["steal_ms_sample_cpu"], 0);
    assert_eq!(v["verdict"]["status"], "fail");
    assert_eq!(v["verdict"]["fail"], 3);
    assert_eq!(v["verdict"]["warn"], 9);
}

#[test]
fn debugfs_preemption_wins_over_the_command_line_and_worse_settings_fail() {
    let root = fixture("voluntary");
    let (r, v) = doctor_json(&root, &[]);
    assert_eq!(r.code, Some(1), "{}", r.show());
    expect(
        &v,
        &root,
        &[
            ("preemption", "fail", "PREEMPT_DYNAMIC, mode voluntary"),
            ("clocksource", "fail", "jiffies"),
            ("rt throttling", "fail", "no CPU time at all"),
            ("cpu isolation", "n/a", "one CPU"),
            ("smt siblings", "n/a", "no CPU topology"),
            ("irq affinity", "n/a", "no /proc/irq"),
            ("cpufreq governor", "n/a", "no cpufreq for CPU 0"),
            ("c-states", "n/a", "no cpuidle states"),
            ("transparent hugepages", "n/a", "no THP"),
            ("memlock limit", "ok", "raises the soft limit"),
            ("rtprio limit", "warn", "only up to priority 50, below 80"),
            ("capabilities", "ok", "the limits allow"),
            ("virtualization", "n/a", "no CPU flags"),
        ],
    );
    assert!(check(&v, "preemption")["from"][1]
        .str()
        .ends_with("sys/kernel/debug/sched/preempt"));
    // With --priority at the limit the rtprio limit suffices.
    let (_, v) = doctor_json(&root, &["--priority", "50"]);
    assert_eq!(check(&v, "rtprio limit")["status"], "ok");
}

#[test]
fn preempt_full_from_the_command_line_and_the_other_models() {
    let root = fixture("full");
    let (_, v) = doctor_json(&root, &[]);
    expect(
        &v,
        &root,
        &[
            ("preemption", "warn", "PREEMPT_DYNAMIC, mode full"),
            ("clocksource", "warn", "acpi_pm"),
            (
                "rt throttling",
                "warn",
                "only 500000 of every 1000000 us (50 %)",
            ),
            (
                "memlock limit",
                "warn",
                "works only while the run maps less",
            ),
            ("rtprio limit", "ok", "CAP_SYS_NICE lifts it"),
            ("capabilities", "ok", "no CAP_IPC_LOCK"),
        ],
    );
    assert!(check(&v, "preemption")["from"][1]
        .str()
        .ends_with("proc/cmdline"));
    assert!(check(&v, "clocksource")["fix"]
        .str()
        .contains("none of the fast clocksources"));
    let (r, v) = doctor_json(&fixture("preempt"), &[]);
    assert_eq!(check(&v, "preemption")["status"], "warn");
    assert!(check(&v, "preemption")["read"]
        .str()
        .starts_with("PREEMPT (fully"));
    assert_eq!(r.code, Some(0), "warnings only: status 0\n{}", r.show());
    assert_eq!(v["verdict"]["status"], "warn");
    let (r, v) = doctor_json(&fixture("none"), &[]);
    assert_eq!(check(&v, "preemption")["status"], "fail");
    assert_eq!(r.code, Some(1));
}

/// The lines say what `--json` says: one line per check in the same order, starting with its
/// status and name, the files read in parentheses, the fix after `fix:`, then the verdict.
/// `text` with the seconds of "over a N s sample" replaced by `N`.
fn without_sample_secs(text: &str) -> String {
    let Some((head, rest)) = text.split_once("over a ") else {
        return text.to_string();
    };
    match rest.split_once(" s sample") {
        Some((secs, tail)) if secs.parse::<f64>().is_ok() => {
            format!("{head}over a N s sample{tail}")
        }
        _ => text.to_string(),
    }
}

#[test]
fn the_lines_carry_the_fields_of_the_json() {
    let root = fixture("stock-vm");
    let (_, v) = doctor_json(&root, &["--cpu", "1"]);
    let r = output_of(
        rt_runner_command(),
        &[
            "doctor",
            "--sample-ms",
            "10",
            "--cpu",
            "1",
            "--root",
            root.to_str().unwrap(),
        ],
    );
    let lines: Vec<&str> = r.stdout.lines().collect();
    let checks = v.member("checks").arr();
    assert_eq!(lines.len(), checks.len() + 1, "{}", r.stdout);
    for (line, c) in lines.iter().zip(checks) {
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(words[0], c.member("status").str(), "{line}");
        assert!(line.contains(c.member("name").str()), "{line}");
        // The steal sample's length is measured (0.0 s, or 0.1 s on a loaded machine), so
        // it may differ between the two invocations; everything else must match.
        assert!(
            without_sample_secs(line).contains(&without_sample_secs(c.member("read").str())),
            "{line}"
        );
        for f in c.member("from").arr() {
            assert!(line.contains(f.str()), "{line}");
        }
        if let Some(fix) = c.member("fix").as_str() {
            assert!(line.ends_with(&format!("; fix: {fix}")), "{line}");
        }
    }
    let last = lines.last().unwrap();
    assert!(last.starts_with("fail  verdict "), "{last}");
    assert!(last.ends_with(v["verdict"]["text"].str()), "{last}");
    assert_eq!(r.stderr, "rt-runner: doctor: 3 checks failed\n");
}

#[test]
fn a_cpu_that_is_not_online_is_a_usage_error() {
    let root = fixture("ready");
    let r = output_of(
        rt_runner_command(),
        &["doctor", "--cpu", "9", "--root", root.to_str().unwrap()],
    );
    assert_eq!(r.code, Some(2), "{}", r.show());
    assert!(
        r.stderr
            .contains("--cpu 9: CPU 9 is not online (online: 0-3, ")
            && r.stderr.contains("sys/devices/system/cpu/online)"),
        "{}",
        r.stderr
    );
}

/// `/dev/cpu_dma_latency` that the user cannot write: a warning where deep idle states are
/// enabled (C6, 100 us), fine where the deepest is shallow (1 us). Needs a user who cannot
/// write a file of root's: as root, the doctor runs as `nobody` on a public copy of the
/// fixtures.
#[test]
fn an_unwritable_cpu_dma_latency_warns_only_with_deep_idle_states() {
    use std::os::unix::fs::PermissionsExt;
    if !is_root() {
        eprintln!("skipped: needs root (to make a file that the doctor's user cannot write)");
        return;
    }
    let public = PublicCopies::new("doctor");
    for (name, status, cpu) in [("stock-vm", "warn", "1"), ("ready", "ok", "3")] {
        let tree = public.dir.join(name);
        copy_tree(&fixture(name), &tree);
        let dev = tree.join("dev");
        fs::create_dir_all(&dev).unwrap();
        fs::set_permissions(&dev, fs::Permissions::from_mode(0o755)).unwrap();
        let f = dev.join("cpu_dma_latency");
        fs::write(&f, b"").unwrap();
        fs::set_permissions(&f, fs::Permissions::from_mode(0o600)).unwrap();
        let mut cmd = Command::new("setpriv");
        cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(&public.bin);
        let out = match cmd
            .args([
                "doctor",
                "--json",
                "--sample-ms",
                "10",
                "--cpu",
                cpu,
                "--root",
            ])
            .arg(&tree)
            .output()
        {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                eprintln!("skipped: setpriv not installed (util-linux)");
                return;
            }
            r => r.expect("run setpriv"),
        };
        let v: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
        let c = check(&v, "c-states");
        assert_eq!(c["status"], status, "{name}: {c}");
        assert!(
            c["read"].str().contains("not writable (Permission denied"),
            "{c}"
        );
        if status == "warn" {
            assert!(
                c["fix"].str().contains("KERNEL==\"cpu_dma_latency\""),
                "{c}"
            );
        }
    }
}

/// Copies a folder tree, every folder 0755 and file 0644.
fn copy_tree(from: &Path, to: &Path) {
    use std::os::unix::fs::PermissionsExt;
    fs::create_dir_all(to).unwrap();
    fs::set_permissions(to, fs::Permissions::from_mode(0o755)).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dst = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &dst);
        } else {
            fs::copy(e.path(), &dst).unwrap();
            fs::set_permissions(&dst, fs::Permissions::from_mode(0o644)).unwrap();
        }
    }
}

/// On this machine: the virtualization check with a steal-time sample and the RT throttling
/// setting as the kernel has it. (The run time, which the issue bounds at 2 s, is printed,
/// not asserted: this VM stalls.)
#[test]
fn on_this_machine_it_reports_virtualization_with_steal_time_and_throttling() {
    let started = std::time::Instant::now();
    let r = output_of(rt_runner_command(), &["doctor", "--json"]);
    let took = started.elapsed();
    assert!(matches!(r.code, Some(0) | Some(1)), "{}", r.show());
    let v: Value = serde_json::from_str(&r.stdout).expect("JSON");
    let virt = check(&v, "virtualization");
    assert_ne!(virt["status"], "n/a", "{virt}");
    assert!(virt["values"]["hypervisor"].is_boolean(), "{virt}");
    assert!(virt["values"]["steal_ms_sample_all"].is_u64(), "{virt}");
    assert!(virt["values"]["steal_ms_since_boot"].is_u64(), "{virt}");
    assert!(
        virt["read"]
            .str()
            .contains("steal time over a 1.0 s sample"),
        "{virt}"
    );
    let has_flag = fs::read_to_string("/proc/cpuinfo")
        .unwrap()
        .lines()
        .any(|l| l.starts_with("flags") && l.split_whitespace().any(|w| w == "hypervisor"));
    assert_eq!(virt["values"]["hypervisor"], has_flag);
    if has_flag {
        assert_ne!(virt["status"], "ok", "{virt}");
    }
    let t = check(&v, "rt throttling");
    let runtime: i64 = fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us")
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(t["values"]["sched_rt_runtime_us"], runtime, "{t}");
    assert!(t["read"].str().contains(&runtime.to_string()), "{t}");
    println!(
        "doctor on this machine took {:.2} s; verdict: {}",
        took.as_secs_f64(),
        v["verdict"]["text"]
    );
}
