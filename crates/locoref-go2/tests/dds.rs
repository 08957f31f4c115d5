//! The DDS transport against Cyclone DDS 0.10.2's own Python types (the stand-in's
//! definitions of SDK2's IDL): a LowCmd sent from Rust arrives in Python field by field equal
//! (and with a CRC Python recomputes as right), a LowState published from Python arrives in
//! Rust field by field equal; and the stand-in drops a LowCmd with a wrong CRC, as the robot
//! does. Skipped without cyclonedds 0.10.2 for Python, failed instead under
//! LOCOREF_REQUIRE_DDS=1.

use locoref_go2::crc::Crc;
use locoref_go2::msg::*;
use locoref_go2::rpc::Release;
use locoref_go2::transport::Transport;
use locoref_go2::wire::{FieldVisitor, Fields};
use locoref_test_support::dds::{dds_python, go2sim_script};
use serde_json::{json, Value};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Gives every field a distinct value.
struct Pattern(u32);

impl Pattern {
    fn next(&mut self) -> u32 {
        self.0 += 1;
        self.0
    }
}

impl FieldVisitor for Pattern {
    fn u8(&mut self, x: &mut u8) {
        *x = (self.next() % 251) as u8;
    }
    fn u16(&mut self, x: &mut u16) {
        *x = (self.next() * 257) as u16;
    }
    fn u32(&mut self, x: &mut u32) {
        *x = self.next().wrapping_mul(2_654_435_761);
    }
    fn i16(&mut self, x: &mut i16) {
        *x = -((self.next() * 97) as i16);
    }
    fn i32(&mut self, x: &mut i32) {
        *x = -((self.next() * 100_003) as i32);
    }
    fn f32(&mut self, x: &mut f32) {
        *x = self.next() as f32 * 0.371 - 50.0;
    }
    fn begin_struct(&mut self, _: usize) {}
    fn end_struct(&mut self, _: usize) {}
}

fn f(x: f32) -> Value {
    json!(x as f64)
}
fn fs(x: &[f32]) -> Value {
    Value::Array(x.iter().map(|v| f(*v)).collect())
}

fn lowcmd_json(c: &LowCmd) -> Value {
    json!({
        "head": c.head, "level_flag": c.level_flag, "frame_reserve": c.frame_reserve,
        "sn": c.sn, "version": c.version, "bandwidth": c.bandwidth,
        "motor_cmd": c.motor_cmd.iter().map(|m| json!({
            "mode": m.mode, "q": f(m.q), "dq": f(m.dq), "tau": f(m.tau), "kp": f(m.kp),
            "kd": f(m.kd), "reserve": m.reserve})).collect::<Vec<_>>(),
        "bms_cmd": {"off": c.bms_cmd.off, "reserve": c.bms_cmd.reserve},
        "wireless_remote": c.wireless_remote.to_vec(), "led": c.led, "fan": c.fan,
        "gpio": c.gpio, "reserve": c.reserve, "crc": c.crc,
    })
}

fn lowstate_json(s: &LowState) -> Value {
    let i = &s.imu_state;
    let b = &s.bms_state;
    json!({
        "head": s.head, "level_flag": s.level_flag, "frame_reserve": s.frame_reserve,
        "sn": s.sn, "version": s.version, "bandwidth": s.bandwidth,
        "imu_state": {"quaternion": fs(&i.quaternion), "gyroscope": fs(&i.gyroscope),
            "accelerometer": fs(&i.accelerometer), "rpy": fs(&i.rpy),
            "temperature": i.temperature},
        "motor_state": s.motor_state.iter().map(|m| json!({
            "mode": m.mode, "q": f(m.q), "dq": f(m.dq), "ddq": f(m.ddq),
            "tau_est": f(m.tau_est), "q_raw": f(m.q_raw), "dq_raw": f(m.dq_raw),
            "ddq_raw": f(m.ddq_raw), "temperature": m.temperature, "lost": m.lost,
            "reserve": m.reserve})).collect::<Vec<_>>(),
        "bms_state": {"version_high": b.version_high, "version_low": b.version_low,
            "status": b.status, "soc": b.soc, "current": b.current, "cycle": b.cycle,
            "bq_ntc": b.bq_ntc, "mcu_ntc": b.mcu_ntc, "cell_vol": b.cell_vol},
        "foot_force": s.foot_force, "foot_force_est": s.foot_force_est, "tick": s.tick,
        "wireless_remote": s.wireless_remote.to_vec(), "bit_flag": s.bit_flag,
        "adc_reel": f(s.adc_reel), "temperature_ntc1": s.temperature_ntc1,
        "temperature_ntc2": s.temperature_ntc2, "power_v": f(s.power_v),
        "power_a": f(s.power_a), "fan_frequency": s.fan_frequency, "reserve": s.reserve,
        "crc": s.crc,
    })
}

#[test]
fn lowcmd_and_lowstate_round_trip_through_cyclones_python_types_field_by_field() {
    let Some(py) = dds_python("round_trip") else {
        return;
    };
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-roundtrip");
    let mut crc = Crc::default();
    let mut state = LowState::default();
    state.walk(&mut Pattern(0));
    state.crc = crc.of(&state);
    let mut cmd = LowCmd::default();
    cmd.walk(&mut Pattern(1000));
    crc.seal(&mut cmd);
    std::fs::write(dir.join("state.json"), lowstate_json(&state).to_string()).unwrap();
    let dump = dir.join("dump.json");
    let domain = 65;
    let _sim = Proc(
        Command::new(&py)
            .arg(go2sim_script())
            .args(["--domain", &domain.to_string(), "--duration", "30"])
            .arg("--publish-json")
            .arg(dir.join("state.json"))
            .arg("--dump")
            .arg(&dump)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let t = Transport::open(domain, "lo", 10).unwrap();
    let mut got: Option<LowState> = None;
    let t0 = Instant::now();
    while (got.is_none() || !dump.exists()) && t0.elapsed() < Duration::from_secs(40) {
        t.send(&cmd).unwrap();
        t.poll(|r| {
            got = Some(r.state.expect("a LowState that decodes"));
        });
        std::thread::sleep(Duration::from_millis(10));
    }
    let got = got.expect("a LowState from Python within 40 s");
    assert_eq!(got, state, "Python → Rust, field by field");
    let d: Value = serde_json::from_str(&std::fs::read_to_string(&dump).unwrap()).unwrap();
    assert_eq!(
        d["lowcmd"],
        lowcmd_json(&cmd),
        "Rust → Python, field by field"
    );
    assert_eq!(d["crc_ok"], true, "Python recomputes the CRC Rust sealed");
}

#[test]
fn the_stand_in_drops_a_lowcmd_with_a_wrong_crc() {
    let Some(py) = dds_python("bad_crc") else {
        return;
    };
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-badcrc");
    let summary = dir.join("summary.json");
    let domain = 66;
    let mut sim = Proc(
        Command::new(&py)
            .arg(go2sim_script())
            .args(["--domain", &domain.to_string(), "--duration", "8"])
            .arg("--summary")
            .arg(&summary)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let t = Transport::open(domain, "lo", 10).unwrap();
    let t0 = Instant::now();
    let mut heard = false;
    while !heard && t0.elapsed() < Duration::from_secs(20) {
        t.poll(|_| heard = true);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(heard, "no LowState from the stand-in");
    let mut crc = Crc::default();
    let mut bad = LowCmd::initial();
    let mut good = LowCmd::initial();
    for j in 0..12 {
        bad.motor_cmd[j].kp = 50.0;
        good.motor_cmd[j].kp = 7.0;
    }
    crc.seal(&mut bad);
    bad.crc ^= 0x8000_0000;
    crc.seal(&mut good);
    let n = 20;
    for c in [bad, good] {
        for _ in 0..n {
            t.send(&c).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    let t0 = Instant::now();
    while sim.0.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the stand-in did not end"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let s: Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let received = s["cmd_received"].as_u64().unwrap();
    let bad_crc = s["cmd_bad_crc"].as_u64().unwrap();
    assert!(
        bad_crc >= n / 2,
        "bad-CRC commands seen: {bad_crc} of {n} ({s})"
    );
    assert!(received > bad_crc, "good commands arrived too ({s})");
    assert_eq!(
        s["max_kp_applied"].as_f64().unwrap(),
        7.0,
        "no bad-CRC command was applied"
    );
}

#[test]
fn the_sport_mode_is_released_through_the_motion_switcher_and_only_then_are_commands_applied() {
    let Some(py) = dds_python("motion_switcher") else {
        return;
    };
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-switcher");
    let summary = dir.join("summary.json");
    let domain = 67;
    let mut sim = Proc(
        Command::new(&py)
            .arg(go2sim_script())
            .args(["--domain", &domain.to_string(), "--duration", "8"])
            .args(["--sport-mode", "normal", "--release-delay", "0.3"])
            .arg("--summary")
            .arg(&summary)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let t = Transport::open(domain, "lo", 10).unwrap();
    let t0 = Instant::now();
    let mut heard = false;
    while !heard && t0.elapsed() < Duration::from_secs(20) {
        t.poll(|_| heard = true);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(heard, "no LowState from the stand-in");
    let mut crc = Crc::default();
    let mut before = LowCmd::initial();
    let mut after = LowCmd::initial();
    for j in 0..12 {
        before.motor_cmd[j].kp = 50.0;
        after.motor_cmd[j].kp = 7.0;
    }
    crc.seal(&mut before);
    crc.seal(&mut after);
    // while the sport mode holds the motors, commands are not applied
    for _ in 0..20 {
        t.send(&before).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut switcher = t.motion_switcher().unwrap();
    let released = switcher
        .release(Duration::from_secs(5), Duration::from_millis(500), 4)
        .unwrap();
    assert_eq!(released, Release::Released("normal".into()));
    let mode = switcher.check_mode(Duration::from_secs(5)).unwrap();
    assert_eq!(mode.map(|m| m.name), Some(String::new()), "no mode active");
    assert_eq!(
        switcher
            .release(Duration::from_secs(5), Duration::from_millis(500), 4)
            .unwrap(),
        Release::NothingActive
    );
    for _ in 0..20 {
        t.send(&after).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let t0 = Instant::now();
    while sim.0.try_wait().unwrap().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the stand-in did not end"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let s: Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert!(
        s["cmd_sport_mode"].as_u64().unwrap() > 0,
        "commands during the sport mode were held back ({s})"
    );
    assert_eq!(
        s["max_kp_applied"].as_f64().unwrap(),
        7.0,
        "only commands after the release were applied ({s})"
    );
    let calls: Vec<Value> = s["motion_switcher"]["calls"].as_array().unwrap().clone();
    let apis: Vec<Value> = calls.iter().map(|c| c[1].clone()).collect();
    let first_release = apis.iter().position(|a| a == 1003).expect("a ReleaseMode");
    let released_at = apis.iter().position(|a| a == "released").expect("released");
    assert!(apis[0] == 1001 && first_release < released_at, "{apis:?}");
    assert_eq!(s["motion_switcher"]["active"], "", "{s}");
}

#[test]
fn without_a_motion_switcher_the_release_says_there_is_none() {
    if dds_python("no_switcher").is_none() {
        return;
    }
    let t = Transport::open(68, "lo", 10).unwrap();
    let r = t
        .motion_switcher()
        .unwrap()
        .release(Duration::from_millis(600), Duration::from_millis(100), 1)
        .unwrap();
    assert_eq!(r, Release::NoService);
    assert!(r.text().contains("no motion switcher answered"));
}
