//! The per-tick log: rows written are read back as written (f32 precision), the file appears
//! under its name only when finished, a file that is not a log is refused with a reason, and
//! the timing summary takes the percentiles of the right rows.

use locoref_go2::log::{header, read_log, timing, LogRow, TickLog};
use locoref_go2::{Cause, Mode};

fn row(k: usize) -> LogRow {
    let mut r = LogRow {
        t: k as f64 * 0.002,
        mode: if k < 3 { Mode::Stand } else { Mode::Walk },
        cause: Cause::Operator,
        arrival: if k == 4 { "bad_crc" } else { "valid" },
        sent: true,
        tick: 100 + k as u32,
        age_rx: 1e-4 * k as f64,
        age_src: 2e-4 * k as f64,
        period: 0.002 + 1e-5 * k as f64,
        compute: 5e-5,
        command: [0.8, 0.0, -0.25],
        ..LogRow::default()
    };
    r.foot_raw = [k as f64, 250.0, -3.0, 18.0];
    r.est_pos = [1.0, -2.0, 0.25];
    for j in 0..12 {
        r.q[j] = 0.1 * j as f64 - 0.5;
        r.out.kp[j] = 20.0;
        r.out.q_des[j] = -(j as f64) * 0.01;
    }
    r
}

#[test]
fn the_log_reads_back_what_was_written_and_appears_when_finished() {
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-log");
    let path = dir.join("log.csv");
    let mut log = TickLog::create(&path).unwrap();
    let rows: Vec<LogRow> = (0..6).map(row).collect();
    for r in &rows {
        log.write(r).unwrap();
    }
    assert!(
        !path.exists(),
        "the log is written under .partial until finished"
    );
    assert_eq!(log.finish().unwrap(), path);
    let back = read_log(&path).unwrap();
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        assert_eq!(
            (a.mode, a.cause, a.arrival, a.tick),
            (b.mode, b.cause, b.arrival, b.tick)
        );
        assert!((a.t - b.t).abs() < 1e-6);
        for j in 0..12 {
            assert_eq!(b.q[j] as f32, a.q[j] as f32);
            assert_eq!(b.out.q_des[j] as f32, a.out.q_des[j] as f32);
        }
        assert_eq!(b.command, a.command);
        assert_eq!(b.foot_raw, a.foot_raw);
    }
    let t = timing(&back);
    // from the second sent row on; ages only of rows computed from a fresh reading
    assert_eq!(t.ticks, 5);
    assert!((t.period[2] - (0.002 + 5e-5)).abs() < 1e-9);
    assert!((t.age_rx[2] - 5e-4).abs() < 1e-9);
    let fresh_ages = [1, 2, 3, 5].map(|k| 1e-4 * k as f64);
    assert!((t.age_rx[0] - fresh_ages[2]).abs() < 1e-9, "{:?}", t.age_rx);
}

#[test]
fn a_log_written_before_the_foot_sensors_columns_still_reads() {
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-oldlog");
    let path = dir.join("log.csv");
    let mut log = TickLog::create(&path).unwrap();
    log.write(&row(1)).unwrap();
    log.finish().unwrap();
    // the same file as an earlier version wrote it: without foot_raw0..3
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let at = lines[0].split(',').position(|c| c == "foot_raw0").unwrap();
    let drop = |l: &str| {
        let mut f: Vec<&str> = l.split(',').collect();
        f.drain(at..at + 4);
        f.join(",")
    };
    std::fs::write(&path, format!("{}\n{}\n", drop(lines[0]), drop(lines[1]))).unwrap();
    let back = read_log(&path).unwrap();
    assert_eq!(back[0].q.map(|x| x as f32), row(1).q.map(|x| x as f32));
    assert!(back[0].foot_raw.iter().all(|x| x.is_nan()));
    assert_eq!(
        back[0].est_pos,
        [1.0, -2.0, 0.25],
        "the columns after it in place"
    );
}

#[test]
fn a_file_that_is_not_a_log_is_refused_with_a_reason() {
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-badlog");
    let p = dir.join("x.csv");
    std::fs::write(&p, "a,b,c\n1,2,3\n").unwrap();
    let e = read_log(&p).unwrap_err();
    assert!(e.contains("not a locoref go2 log"), "{e}");
    std::fs::write(&p, format!("{}\n1,2\n", header())).unwrap();
    let e = read_log(&p).unwrap_err();
    assert!(e.contains("line 2") && e.contains("fields"), "{e}");
}
