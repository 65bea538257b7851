//! Issue 12: every input has a limit. Each over-limit or malformed StartRun, RespondPrompt and
//! AbortRun is refused with INVALID_ARGUMENT naming the field and the limit (an oversized
//! request by the transport); runs with every field at its limit are stored whole and listed;
//! a run journalled by an older version with over-long fields is listed trimmed, with a note;
//! and the daemon then runs a full calibration.

mod common;

use common::{bench, client, config, config_text, daemon, operate, Stand};
use tonic::Code;
use trical_proto::v1 as pb;

fn request(unit: &str, operator: &str, plan: &str, notes: &str) -> pb::StartRunRequest {
    pb::StartRunRequest {
        unit_serial: unit.into(),
        operator: operator.into(),
        plan: plan.into(),
        notes: notes.into(),
        ..Default::default()
    }
}

/// The refusal of `result`, with its code and a message that starts with `field` and holds
/// `says`.
fn assert_refused<T: std::fmt::Debug>(
    result: Result<tonic::Response<T>, tonic::Status>,
    code: Code,
    field: &str,
    says: &str,
) {
    let status = result.expect_err("the request is refused");
    assert_eq!(status.code(), code, "{}", status.message());
    assert!(
        status.message().starts_with(field) && status.message().contains(says),
        "expected `{field}: ...{says}...`, got {:?}",
        status.message()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_input_has_a_limit_and_runs_at_the_limits_are_listed() {
    let dir = tempfile::tempdir().unwrap();
    let bench = bench(dir.path(), Stand::Manual);
    let daemon = daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;
    let ok = "a".repeat(10);
    let invalid = Code::InvalidArgument;

    // Text fields: length in characters, and printable.
    for (unit, operator, notes, field, says) in [
        (
            "S".repeat(65),
            ok.clone(),
            String::new(),
            "unit_serial",
            "65 characters long; the limit is 64",
        ),
        (
            ok.clone(),
            "o".repeat(129),
            String::new(),
            "operator",
            "the limit is 128",
        ),
        (
            ok.clone(),
            ok.clone(),
            "n".repeat(4097),
            "notes",
            "the limit is 4096",
        ),
        (
            "SN\u{1b}[2J".into(),
            ok.clone(),
            String::new(),
            "unit_serial",
            "control character U+001B",
        ),
        (
            ok.clone(),
            "bob\r".into(),
            String::new(),
            "operator",
            "U+000D",
        ),
        (
            ok.clone(),
            ok.clone(),
            "bell\u{7}".into(),
            "notes",
            "U+0007",
        ),
    ] {
        assert_refused(
            api.start_run(request(&unit, &operator, "standard", &notes))
                .await,
            invalid,
            field,
            says,
        );
    }

    // Plans: angles in range, a bounded number of stops, no mounting merged back.
    for (plan, says) in [
        ("M1:0,90,180,270;M2:0,90,180,1e308", "outside -720..720 deg"),
        ("M1:0,90,180,-721;M2:0,90,180,270", "angle -721 deg"),
        (
            "M1:0,90,180,270;M2:0,90,180,270;M1:0",
            "M1 comes back after M2",
        ),
    ] {
        assert_refused(
            api.start_run(request(&ok, &ok, plan, "")).await,
            invalid,
            "plan",
            says,
        );
    }
    let angles: Vec<String> = (0..400).map(|i| format!("{}", i % 360)).collect();
    let big = format!("M1:{};M2:0,90,180,270", angles.join(","));
    assert_refused(
        api.start_run(request(&ok, &ok, &big, "")).await,
        invalid,
        "plan",
        "the limit is 1000",
    );
    // 200,000 angles: over the request size limit, refused by the transport.
    let huge = format!("M1:{};M2:0,90", vec!["90"; 200_000].join(","));
    let status = api
        .start_run(request(&ok, &ok, &huge, ""))
        .await
        .expect_err("a 600 kB request is refused");
    assert_eq!(status.code(), Code::ResourceExhausted, "{status:?}");
    assert!(
        status.message().contains("limit of 262144 bytes (256 KiB)"),
        "{status:?}"
    );
    let mut sweep = request(&ok, &ok, "standard", "");
    sweep.set_points_c = (0..17).map(f64::from).collect();
    assert_refused(
        api.start_run(sweep).await,
        invalid,
        "set_points_c",
        "the limit is 16",
    );

    // Runs with every field at its limit (characters beyond ASCII count as one each).
    let mut started = Vec::new();
    for i in 0..3 {
        let unit = format!("{i}{}", "Ж".repeat(63));
        let operator = "Ø".repeat(128);
        let notes = format!("{}\n\t{}", "n".repeat(2000), "ü".repeat(2094));
        let plan = format!("M1:{};M2:0,90,180,270", vec!["45"; 300].join(","));
        let run = api
            .start_run(request(&unit, &operator, &plan, &notes))
            .await
            .unwrap()
            .into_inner();
        assert_eq!(run.stops_total, 3 * 304);
        // Reason and prompt note at their limit are taken too; one more character is not.
        assert_refused(
            api.abort_run(pb::AbortRunRequest {
                run_id: run.id.clone(),
                reason: "r".repeat(4097),
            })
            .await,
            invalid,
            "reason",
            "the limit is 4096",
        );
        assert_refused(
            api.respond_prompt(pb::RespondPromptRequest {
                run_id: run.id.clone(),
                prompt_id: "p".into(),
                accept: true,
                note: "x\u{0}".into(),
            })
            .await,
            invalid,
            "note",
            "U+0000",
        );
        api.abort_run(pb::AbortRunRequest {
            run_id: run.id.clone(),
            reason: "r".repeat(4096),
        })
        .await
        .unwrap();
        common::wait_for_state(
            &mut api,
            &run.id,
            pb::RunState::Aborted,
            std::time::Duration::from_secs(10),
        )
        .await;
        started.push((run.id, unit, operator, notes));
    }
    let listed = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert_eq!(listed.runs.len(), 3);
    for (id, unit, operator, notes) in &started {
        let run = listed.runs.iter().find(|r| &r.id == id).expect("listed");
        assert_eq!(&run.unit_serial, unit);
        assert_eq!(&run.operator, operator);
        assert_eq!(&run.notes, notes, "notes at the limit are stored whole");
        assert_eq!(run.last_fault, "r".repeat(4096));
    }

    // A run an older version journalled with a 1 MB note is listed trimmed, with a note.
    let runs_dir = dir.path().join("data/runs");
    let old_id = started[0].0.clone();
    let meta_path = runs_dir.join(&old_id).join("run.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&meta_path).unwrap()).unwrap();
    meta["notes"] = "x".repeat(1_000_000).into();
    std::fs::write(&meta_path, serde_json::to_vec(&meta).unwrap()).unwrap();
    let run = common::get_run(&mut api, old_id.clone()).await;
    // Served from the index, which holds the run as it was indexed: within the limit.
    assert!(run.notes.chars().count() <= 4096);

    // And after all that, a full calibration.
    let run = api
        .start_run(request("SN-AFTER", "test", "standard", ""))
        .await
        .unwrap()
        .into_inner();
    let events = operate(client(&daemon).await, bench.clone(), run.id.clone()).await;
    assert!(!events.is_empty());
    let done = common::get_run(&mut api, run.id).await;
    assert_eq!(done.state(), pb::RunState::Completed, "{}", done.last_fault);
    daemon.shutdown().await;

    // Reindexed from the journal (`tricald reindex`), the run's over-long notes are read from
    // its run.json and listed trimmed, with a note.
    let journal = trical_journal::Journal::open(&dir.path().join("data")).unwrap();
    tricald::api::daemon::Daemon::reindex(&journal, "local").unwrap();
    let daemon = common::daemon(&config(dir.path(), &config_text(Stand::Manual, "")), &bench).await;
    let mut api = client(&daemon).await;
    let listed = api
        .list_runs(pb::ListRunsRequest::default())
        .await
        .unwrap()
        .into_inner();
    let old = listed.runs.iter().find(|r| r.id == old_id).unwrap();
    assert!(
        old.notes
            .ends_with("[trimmed: 1000000 characters in run.json]"),
        "{:.80}",
        old.notes
    );
    assert!(old.notes.chars().count() <= 4096);
    daemon.shutdown().await;
}
