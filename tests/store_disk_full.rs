//! A disk that fills during a trial stops the session cleanly (issue 15,
//! storage): the real `smg demo` binary records the quick protocol into
//! an 8 MB tmpfs (a real full disk, ENOSPC, in a private mount namespace made
//! by `unshare -rm`, so no privileges are needed), which fills during the
//! first trial's recording. The run ends with one line that says the disk
//! is full and how to continue; the trial is in `trials.csv` as
//! `interrupted` with `disk full: …` as its reason, `events.csv` has the
//! fault and a clean `session_stop`, every CSV file parses (the rows written
//! before the disk filled are all there), and the space the runner held back
//! for this is given back.

mod support;

use std::process::Command;

use support::store::TempRoot;

fn read_csv(path: &std::path::Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head = r.headers().unwrap().clone();
    r.records()
        .map(|row| {
            let row = row.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            head.iter()
                .zip(row.iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn a_disk_that_fills_during_a_trial_stops_the_session_with_the_trial_marked() {
    let test = "a_disk_that_fills_during_a_trial_stops_the_session_with_the_trial_marked";
    let root = TempRoot::new("disk-full");
    let mnt = root.path().join("disk");
    let copy = root.path().join("copy");
    std::fs::create_dir_all(&mnt).unwrap();
    std::fs::create_dir_all(&copy).unwrap();
    // Can this machine make a private mount namespace?
    let probe = Command::new("unshare")
        .args(["-rm", "sh", "-c"])
        .arg(format!(
            "mount -t tmpfs -o size=1m tmpfs '{}'",
            mnt.display()
        ))
        .output();
    match probe {
        Ok(o) if o.status.success() => {}
        other => {
            support::skip(
                test,
                &format!("unshare -rm with a tmpfs mount is not allowed here: {other:?}"),
            );
            return;
        }
    }
    // The files live only inside the namespace: copy them out before it
    // goes.
    let script = format!(
        "mount -t tmpfs -o size=8m tmpfs '{mnt}' || exit 99; \
         '{smg}' demo --protocol protocols/quick.toml --headless --record --sessions '{mnt}'; \
         rc=$?; cp -a '{mnt}/.' '{copy}/'; exit $rc",
        mnt = mnt.display(),
        copy = copy.display(),
        smg = env!("CARGO_BIN_EXE_smg"),
    );
    let o = Command::new("unshare")
        .args(["-rm", "sh", "-c", &script])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("the disk is full"))
        .unwrap_or_else(|| panic!("no line says the disk is full: {err}"));
    assert!(line.contains("No space left on device"), "{line}");
    assert!(
        line.contains("the running trial is marked interrupted"),
        "{line}"
    );
    assert!(line.contains("smg run --resume"), "{line}");

    let ses = copy.join("sub-SIM01").join("ses-01");
    let trials = read_csv(&ses.join("trials.csv"));
    let cut: Vec<_> = trials
        .iter()
        .filter(|t| t["status"] == "interrupted")
        .collect();
    assert_eq!(cut.len(), 1, "{trials:?}");
    let trial = cut[0];
    assert!(trial["reason"].starts_with("disk full: "), "{trial:?}");
    assert!(
        trial["reason"].contains("No space left on device"),
        "{trial:?}"
    );
    // Its rows so far are all there and parse.
    let frames = read_csv(&ses.join(&trial["frames_file"]));
    assert!(!frames.is_empty());
    assert_eq!(trial["frames"], frames.len().to_string(), "{trial:?}");

    let events = read_csv(&ses.join("events.csv"));
    assert!(
        events
            .iter()
            .any(|e| e["kind"] == "fault" && e["detail"].starts_with("disk full: ")),
        "{events:?}"
    );
    let stop = events
        .iter()
        .rev()
        .find(|e| e["kind"] == "session_stop")
        .unwrap_or_else(|| panic!("no session_stop: {events:?}"));
    assert!(stop["detail"].contains("the disk is full"), "{stop:?}");
    // Every CSV of the session parses.
    for f in std::fs::read_dir(&ses).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "csv") {
            read_csv(&p);
        }
    }
    // The reserve is given back.
    let left: Vec<String> = std::fs::read_dir(&copy)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".smg-reserve"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
