//! Integration tests of the run journal: layout, round trips, and recovery from torn writes.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;

use serde_json::json;
use trical_journal::{Journal, JournalError, RunMeta, RunState};
use trical_solver::{simulate::example_test, Reading, TestPlan};

fn meta(id: &str) -> RunMeta {
    RunMeta {
        id: id.to_string(),
        unit_serial: "SN123".to_string(),
        operator: "ada".to_string(),
        plan: TestPlan::standard(),
        plan_name: "standard".to_string(),
        solver: "least_squares".to_string(),
        model: "linear".to_string(),
        notes: "first article".to_string(),
        created_utc: "2026-12-13T16:31:02Z".to_string(),
        state: RunState::Running,
        daemon_version: "0.1.0".to_string(),
        instruments: BTreeMap::from([("voltmeter_x".to_string(), "KEITHLEY,2000".to_string())]),
        config: json!({"bench": {"stage": "sim"}}),
        check_standard_deviations: Vec::new(),
        last_fault: None,
        coefficients_from_run: None,
        coefficients_from_bench: None,
        checked_coefficients: None,
        interrupted: false,
        sweep: None,
        estimated_duration_s: 0.0,
        certificate: Default::default(),
        approvals: Vec::new(),
        certificate_revision: 0,
    }
}

fn readings() -> Vec<Reading> {
    example_test(&TestPlan::standard(), 1).1
}

/// Appends raw bytes to a file, as a write cut short by a kill would leave them.
fn tear(path: &std::path::Path, bytes: &[u8]) {
    let mut f = fs::OpenOptions::new().append(true).open(path).unwrap();
    f.write_all(bytes).unwrap();
}

#[test]
fn create_open_and_list() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    assert!(tmp.path().join("runs").is_dir());
    assert!(journal.run_ids().unwrap().is_empty());
    let b = journal.create_run(&meta("b-run")).unwrap();
    journal.create_run(&meta("a-run")).unwrap();
    assert_eq!(b.id(), "b-run");
    assert_eq!(b.dir(), tmp.path().join("runs/b-run"));
    for file in ["run.json", "readings.csv", "events.jsonl"] {
        assert!(b.dir().join(file).is_file(), "{file}");
    }
    fs::write(tmp.path().join("runs/stray-file"), "x").unwrap();
    fs::create_dir(tmp.path().join("runs/.hidden")).unwrap();
    assert_eq!(journal.run_ids().unwrap(), ["a-run", "b-run"]);

    let again = Journal::open(tmp.path())
        .unwrap()
        .open_run("a-run")
        .unwrap();
    assert_eq!(again.meta().unwrap(), meta("a-run"));
    assert!(matches!(
        journal.create_run(&meta("a-run")),
        Err(JournalError::Exists { .. })
    ));
    let missing = journal.open_run("nope").unwrap_err();
    assert!(matches!(missing, JournalError::NotFound { .. }));
    assert!(missing.to_string().contains("runs"), "{missing}");
}

#[test]
fn meta_round_trips_and_rewrites_atomically() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let run = journal.create_run(&meta("r")).unwrap();
    let mut m = run.meta().unwrap();
    assert_eq!(m, meta("r"));
    m.state = RunState::Suspended;
    m.last_fault = Some("voltmeter_x: timeout".to_string());
    m.interrupted = true;
    run.write_meta(&m).unwrap();
    assert_eq!(run.meta().unwrap(), m);
    assert!(!run.dir().join("run.json.tmp").exists());
    let text = fs::read_to_string(run.dir().join("run.json")).unwrap();
    assert!(text.contains("\"suspended\""), "{text}");

    let err = run.write_meta(&meta("other")).unwrap_err();
    assert!(matches!(err, JournalError::Invalid { .. }), "{err}");
    assert_eq!(run.meta().unwrap(), m);
}

#[test]
fn readings_round_trip_and_header_only_is_empty() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let mut run = journal.create_run(&meta("r")).unwrap();
    let empty = run.readings().unwrap();
    assert!(empty.items.is_empty() && empty.dropped_torn_line.is_none());

    let all = readings();
    assert_eq!(all.len(), 54);
    for r in &all {
        run.append_reading(r).unwrap();
    }
    let back = run.readings().unwrap();
    assert_eq!(back.items, all);
    assert_eq!(back.dropped_torn_line, None);
    assert!(run.repairs().is_empty());

    let bytes = run.readings_csv_bytes().unwrap();
    assert_eq!(bytes, fs::read(run.dir().join("readings.csv")).unwrap());
    assert!(bytes.starts_with(trical_readings::header_line().as_bytes()));
    let parsed = trical_readings::parse(bytes.as_slice()).unwrap();
    assert_eq!(parsed.readings, all);
}

#[test]
fn a_run_begun_before_the_settling_columns_gets_rows_in_its_own_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let run = journal.create_run(&meta("old")).unwrap();
    let path = run.dir().join("readings.csv");
    let all = readings();
    // As the daemon before the settling columns wrote it: the 14-column header, one row.
    fs::write(
        &path,
        format!(
            "{}\n{}\n",
            trical_readings::legacy_header_line(),
            trical_readings::format_legacy_row(&all[0])
        ),
    )
    .unwrap();
    drop(run);
    let mut run = journal.open_run("old").unwrap();
    let mut settled = all[1].clone();
    settled.settling = Some(trical_solver::StopSettling {
        settle_s: 12.0,
        residual_v: [0.0; 3],
        settled: true,
    });
    run.append_reading(&settled).unwrap();
    let back = run.readings().unwrap().items;
    // The resumed run reads whole; the new row's settling is in its events only.
    assert_eq!(back, vec![all[0].clone(), all[1].clone()]);
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.lines().all(|l| l.split(',').count() == 14), "{text}");
}

#[test]
fn torn_reading_is_dropped_then_truncated_and_nothing_is_lost_or_duplicated() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let all = readings();
    let path = {
        let mut run = journal.create_run(&meta("r")).unwrap();
        for r in &all[..10] {
            run.append_reading(r).unwrap();
        }
        run.dir().join("readings.csv")
    };
    tear(&path, b"M1,2,2,45,,0.0712");

    let mut run = journal.open_run("r").unwrap();
    assert!(
        fs::read(&path).unwrap().ends_with(b"0.0712"),
        "open must not modify"
    );
    let seen = run.readings().unwrap();
    assert_eq!(seen.items, all[..10]);
    assert_eq!(seen.dropped_torn_line.as_deref(), Some("M1,2,2,45,,0.0712"));

    for r in &all[10..] {
        run.append_reading(r).unwrap();
    }
    assert_eq!(run.repairs().len(), 1);
    assert_eq!(run.repairs()[0].path, path);
    assert_eq!(run.repairs()[0].dropped, "M1,2,2,45,,0.0712");
    let after = run.readings().unwrap();
    assert_eq!(after.items, all);
    assert_eq!(after.dropped_torn_line, None);
    drop(run);

    let reopened = journal.open_run("r").unwrap();
    assert_eq!(reopened.readings().unwrap().items, all);
    assert!(
        trical_readings::parse(reopened.readings_csv_bytes().unwrap().as_slice())
            .unwrap()
            .readings
            == all
    );
}

#[test]
fn a_stop_measured_again_replaces_its_first_reading_in_the_solve_and_both_are_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let mut run = journal.create_run(&meta("r")).unwrap();
    let all = readings();
    for r in &all[..10] {
        run.append_reading(r).unwrap();
    }
    // No re-measurement: no file, and the solve's readings are the recorded ones.
    assert!(!run.dir().join("remeasured.csv").exists());
    assert!(run.remeasured().unwrap().items.is_empty());
    assert_eq!(run.solved_readings().unwrap(), all[..10]);

    let mut again = all[4].clone();
    again.u_v[1] += 2e-5;
    again.time_utc = Some("2026-12-24T22:00:00Z".to_string());
    run.append_remeasured(5, &again).unwrap();
    // A torn re-measurement (a kill mid-write) is dropped, then cut off by the next append.
    tear(&run.dir().join("remeasured.csv"), b"7,M1,1");
    let reopened = journal.open_run("r").unwrap();
    let back = reopened.remeasured().unwrap();
    assert_eq!(back.items, vec![(5, again.clone())]);
    assert_eq!(back.dropped_torn_line.as_deref(), Some("7,M1,1"));
    // The writer after the kill is a new handle, whose first append cuts the torn tail.
    let mut run = journal.open_run("r").unwrap();
    let mut newest = all[4].clone();
    newest.u_v[2] -= 1e-6;
    run.append_remeasured(5, &newest).unwrap();
    assert_eq!(run.repairs().len(), 1);

    let reopened = journal.open_run("r").unwrap();
    assert_eq!(
        reopened.readings().unwrap().items,
        all[..10],
        "readings.csv as first measured"
    );
    let solved = reopened.solved_readings().unwrap();
    assert_eq!(solved[4], newest, "the newest re-measurement");
    assert_eq!(solved[..4], all[..4]);
    assert_eq!(solved[5..], all[5..10]);
    let text = fs::read_to_string(run.dir().join("remeasured.csv")).unwrap();
    assert!(text.starts_with("stop,mounting,"), "{text}");
    assert_eq!(text.lines().count(), 3, "{text}");

    // A re-measurement of a stop never recorded is a corrupt file, named.
    run.append_remeasured(11, &newest).unwrap();
    let err = run.solved_readings().unwrap_err().to_string();
    assert!(
        err.contains("remeasured.csv") && err.contains("stop 11, of 10"),
        "{err}"
    );
}

#[test]
fn torn_header_is_replaced_by_a_fresh_header() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let path = journal
        .create_run(&meta("r"))
        .unwrap()
        .dir()
        .join("readings.csv");
    fs::write(&path, "mounting,pass,posi").unwrap();
    let mut run = journal.open_run("r").unwrap();
    let seen = run.readings().unwrap();
    assert!(seen.items.is_empty());
    assert_eq!(
        seen.dropped_torn_line.as_deref(),
        Some("mounting,pass,posi")
    );
    let first = readings().swap_remove(0);
    run.append_reading(&first).unwrap();
    assert_eq!(run.readings().unwrap().items, [first]);
}

#[test]
fn torn_event_is_dropped_then_truncated() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let path = {
        let mut run = journal.create_run(&meta("r")).unwrap();
        assert!(run.events().unwrap().items.is_empty());
        run.append_event(&json!({"seq": 1, "kind": "started"}))
            .unwrap();
        run.append_event(&json!({"seq": 2, "kind": "note", "text": "a\nb"}))
            .unwrap();
        run.dir().join("events.jsonl")
    };
    tear(&path, br#"{"seq": 3, "ki"#);

    let mut run = journal.open_run("r").unwrap();
    let seen = run.events().unwrap();
    assert_eq!(seen.items.len(), 2);
    assert_eq!(seen.items[1]["text"], "a\nb");
    assert_eq!(seen.dropped_torn_line.as_deref(), Some(r#"{"seq": 3, "ki"#));
    run.append_event(&json!({"seq": 3, "kind": "resumed"}))
        .unwrap();
    let after = run.events().unwrap();
    assert_eq!(after.dropped_torn_line, None);
    let seqs: Vec<_> = after.items.iter().map(|e| e["seq"].as_u64()).collect();
    assert_eq!(seqs, [Some(1), Some(2), Some(3)]);
    assert_eq!(run.repairs().len(), 1);

    let err = run.append_event(&json!([1, 2])).unwrap_err();
    assert!(matches!(err, JournalError::Invalid { .. }), "{err}");
}

#[test]
fn events_written_then_synced_in_a_group_read_back_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let mut run = journal.create_run(&meta("r")).unwrap();
    let sync = run.events_sync().unwrap();
    run.write_event(&json!({"seq": 1, "kind": "started"}))
        .unwrap();
    run.write_event(&json!({"seq": 2, "kind": "note"})).unwrap();
    // Written (visible to a reader, kept if the process is killed) before any sync.
    let seqs = |run: &trical_journal::RunJournal| -> Vec<Option<u64>> {
        let seen = run.events().unwrap();
        assert_eq!(seen.dropped_torn_line, None);
        seen.items.iter().map(|e| e["seq"].as_u64()).collect()
    };
    assert_eq!(seqs(&run), [Some(1), Some(2)]);
    sync.sync().unwrap();
    run.append_event(&json!({"seq": 3, "kind": "fsynced"}))
        .unwrap();
    run.write_event(&json!({"seq": 4, "kind": "last"})).unwrap();
    run.sync_events().unwrap();
    assert_eq!(
        seqs(&journal.open_run("r").unwrap()),
        [1, 2, 3, 4].map(Some)
    );
    let err = run.write_event(&json!("not an object")).unwrap_err();
    assert!(matches!(err, JournalError::Invalid { .. }), "{err}");
}

#[test]
fn zeros_left_by_a_power_cut_end_the_lines_and_are_cut_off() {
    // Unsynced lines after a power cut: a block that never reached the disk reads as zeros,
    // and a later line that did follows it. Neither was ever synced, so both are the torn tail.
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let path = {
        let mut run = journal.create_run(&meta("r")).unwrap();
        run.append_event(&json!({"seq": 1, "kind": "started"}))
            .unwrap();
        run.dir().join("events.jsonl")
    };
    tear(
        &path,
        b"{\"seq\":2,\0\0\0\0\0\0\0\0\"kind\":\"b\"}\n{\"seq\":4}\n",
    );
    let mut run = journal.open_run("r").unwrap();
    let seen = run.events().unwrap();
    assert_eq!(seen.items.len(), 1);
    assert!(seen
        .dropped_torn_line
        .as_deref()
        .unwrap()
        .contains("\"seq\":4"));
    run.write_event(&json!({"seq": 2, "kind": "again"}))
        .unwrap();
    let after = run.events().unwrap();
    assert_eq!(after.dropped_torn_line, None);
    let seqs: Vec<_> = after.items.iter().map(|e| e["seq"].as_u64()).collect();
    assert_eq!(seqs, [Some(1), Some(2)]);
    assert_eq!(run.repairs().len(), 1);
}

#[test]
fn corrupt_middle_lines_are_errors_with_line_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let mut run = journal.create_run(&meta("r")).unwrap();
    for r in &readings()[..3] {
        run.append_reading(r).unwrap();
    }
    let path = run.dir().join("readings.csv");
    let text = fs::read_to_string(&path).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[2] = "M1,1,2,45,,abc,0.1,0.2,,,,1,,,,,,,";
    fs::write(&path, lines.join("\n") + "\n").unwrap();
    match run.readings().unwrap_err() {
        JournalError::Corrupt { path: p, line, .. } => assert_eq!((p, line), (path.clone(), 3)),
        other => panic!("{other}"),
    }
    let message = run.readings().unwrap_err().to_string();
    assert!(
        message.contains("readings.csv: line 3: column ux_v"),
        "{message}"
    );

    let events = run.dir().join("events.jsonl");
    fs::write(&events, "{\"seq\":1}\nnot json\n{\"seq\":3}\n").unwrap();
    match run.events().unwrap_err() {
        JournalError::Corrupt { path: p, line, .. } => assert_eq!((p, line), (events, 2)),
        other => panic!("{other}"),
    }
}

#[test]
fn result_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let run = journal.create_run(&meta("r")).unwrap();
    assert_eq!(run.result().unwrap(), None);
    let result = json!({"coefficients": {"u0": [0.07, 0.19, 0.41]}, "check": "pass"});
    run.write_result(&result).unwrap();
    assert_eq!(run.result().unwrap(), Some(result.clone()));
    let second = json!({"coefficients": null});
    run.write_result(&second).unwrap();
    assert_eq!(run.result().unwrap(), Some(second));
    assert!(!run.dir().join("result.json.tmp").exists());
    fs::write(run.dir().join("result.json"), "{").unwrap();
    assert!(matches!(run.result(), Err(JournalError::Json { .. })));
}

#[test]
fn reading_that_would_span_lines_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let mut run = journal.create_run(&meta("r")).unwrap();
    let mut r = readings()[0].clone();
    r.time_utc = Some("2026-12-13\nT16:31:02Z".to_string());
    assert!(matches!(
        run.append_reading(&r),
        Err(JournalError::Invalid { .. })
    ));
    assert!(run.readings().unwrap().items.is_empty());
}

#[test]
fn new_ids_are_sanitised_and_unique() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let id = journal.new_run_id("SN 12/../3", "2026-12-13T16:31:02.123Z");
    assert_eq!(id, "20261213T163102Z-SN_12____3");
    journal.create_run(&meta(&id)).unwrap();
    let second = journal.new_run_id("SN 12/../3", "2026-12-13T16:31:02.123Z");
    assert_eq!(second, format!("{id}-2"));
    journal.create_run(&meta(&second)).unwrap();
    assert_eq!(
        journal.new_run_id("SN 12/../3", "2026-12-13T16:31:02.123Z"),
        format!("{id}-3")
    );
    assert_eq!(
        journal.new_run_id("SN123", "20261213T163102Z"),
        "20261213T163102Z-SN123"
    );
    assert_eq!(journal.new_run_id("", ""), "run");
    assert_eq!(journal.new_run_id("..", ""), "__");
}

#[test]
fn bad_ids_are_rejected() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    for bad in ["", "..", "../x", "a/b", "/etc", ".x", "a b"] {
        let err = journal.open_run(bad).unwrap_err();
        assert!(matches!(err, JournalError::BadId { .. }), "{bad:?}: {err}");
        assert!(matches!(
            journal.create_run(&meta(bad)),
            Err(JournalError::BadId { .. })
        ));
    }
    assert!(journal.run_ids().unwrap().is_empty());
}

/// The descriptors this process holds open (Linux).
fn open_descriptors() -> usize {
    fs::read_dir("/proc/self/fd").unwrap().count()
}

#[test]
fn reading_runs_holds_no_descriptors_and_writing_holds_them_until_closed() {
    let tmp = tempfile::tempdir().unwrap();
    let journal = Journal::open(tmp.path()).unwrap();
    let before = open_descriptors();
    let mut held = Vec::new();
    for i in 0..300 {
        let id = format!("run-{i:03}");
        drop(journal.create_run(&meta(&id)).unwrap());
        let run = journal.open_run(&id).unwrap();
        run.meta().unwrap();
        run.readings().unwrap();
        run.events().unwrap();
        run.sync_files().unwrap();
        let sync = run.events_sync().unwrap();
        sync.sync().unwrap();
        assert_eq!(run.open_descriptors(), 0);
        held.push((run, sync));
    }
    // 300 open handles, read and synced, and not one descriptor more than before.
    assert!(
        open_descriptors() <= before + 1,
        "{} descriptors open for 300 read handles (had {before})",
        open_descriptors()
    );

    let (mut run, _) = held.pop().unwrap();
    for reading in readings().iter().take(3) {
        run.append_reading(reading).unwrap();
    }
    run.write_event(&json!({"seq": 1})).unwrap();
    assert_eq!(run.open_descriptors(), 2);
    run.close_files();
    assert_eq!(run.open_descriptors(), 0);
    // Appending again after a close opens them again and goes on at the end of the file.
    run.append_reading(&readings()[3]).unwrap();
    assert_eq!(run.readings().unwrap().items.len(), 4);
    assert_eq!(run.open_descriptors(), 1);
}
