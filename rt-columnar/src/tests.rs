use super::*;
use std::io::Read;

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rt-columnar-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn table() -> Table {
    let col = |n: &str, kind| Column {
        name: n.into(),
        kind,
    };
    Table {
        columns: vec![
            col("step", Kind::Int64),
            col("t_s", Kind::Double),
            col("x.a,b", Kind::Double),
        ],
        note: Some("# a note".into()),
    }
}

#[test]
fn parts_of_n_steps_read_back_as_the_csv_text() {
    let dir = scratch("parts");
    let mut w = PartWriter::create(&dir, &table(), 4).unwrap();
    let mut want = String::from("# a note\nstep,t_s,\"x.a,b\"\n");
    for step in 0..10u64 {
        w.begin_row(step);
        w.int(step as i64);
        w.double((step != 3).then_some(step as f64 * 0.1));
        w.double(Some(if step == 5 { f64::NAN } else { -0.0 }));
        w.end_row();
        let t = if step == 3 {
            String::new()
        } else {
            ryu::Buffer::new().format(step as f64 * 0.1).to_string()
        };
        let x = if step == 5 { "NaN" } else { "-0.0" };
        want.push_str(&format!("{step},{t},{x}\n"));
    }
    // Parts 0 and 1 are closed by the rows of the next; part 2 is still being written.
    let parts = Parts::list(&dir).unwrap();
    assert_eq!(parts.parts.len(), 2);
    assert!(parts.unfinished.is_some());
    w.flush();
    let parts = Parts::list(&dir).unwrap();
    assert_eq!(
        parts.missing("trace").unwrap().as_deref(),
        Some("trace: steps 0..=7 on disk, 2 steps of the unfinished last part are missing")
    );
    w.close();
    let parts = Parts::list(&dir).unwrap();
    let names: Vec<_> = parts.parts.iter().map(|(k, _)| *k).collect();
    assert_eq!(names, [0, 1, 2]);
    assert_eq!(parts.unfinished, None);
    assert_eq!(parts.missing("trace").unwrap(), None);
    let mut text = String::new();
    CsvReader::new(&parts).read_to_string(&mut text).unwrap();
    assert_eq!(text, want);
    assert_eq!(
        w.bytes_on_disk(),
        parts
            .parts
            .iter()
            .map(|(_, p)| std::fs::metadata(p).unwrap().len())
            .sum::<u64>()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn open_table_prefers_the_csv_and_finds_the_folder() {
    let dir = scratch("open");
    std::fs::create_dir_all(dir.join("timing")).unwrap();
    assert!(matches!(
        open_table(&dir, "timing"),
        Some(TableSource::Parquet(_))
    ));
    std::fs::write(dir.join("timing.csv"), "step\n").unwrap();
    assert!(matches!(
        open_table(&dir, "timing"),
        Some(TableSource::Csv(_))
    ));
    assert_eq!(open_table(&dir, "trace"), None);
    std::fs::remove_dir_all(&dir).unwrap();
}
