//! MuJoCo errors never pass silently: load errors are Rust errors that carry MuJoCo's
//! message, and a runtime error prints a clear message before the process exits non-zero.

use locoref_model::{Go2Model, ModelError};
use std::process::Command;

#[test]
fn a_broken_model_file_is_a_rust_error_naming_the_problem() {
    let dir = std::env::temp_dir().join(format!("locoref-bad-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.xml");
    std::fs::write(
        &path,
        "<mujoco><worldbody><geom type='sphere' size='-1'/></worldbody></mujoco>",
    )
    .unwrap();
    match Go2Model::load_file(&path) {
        Err(ModelError::Load(msg)) => assert!(msg.contains("bad.xml"), "{msg}"),
        other => panic!("expected a load error, got {other:?}"),
    }
    std::fs::write(
        &path,
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>",
    )
    .unwrap();
    match Go2Model::load_file(&path) {
        Err(ModelError::Shape(msg)) => assert!(msg.contains("nq=7"), "{msg}"),
        other => panic!("expected a shape error, got {other:?}"),
    }
    match Go2Model::load_file(&dir.join("missing.xml")) {
        Err(ModelError::Load(msg)) => assert!(msg.contains("no such file"), "{msg}"),
        other => panic!("expected a load error, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_runtime_mujoco_error_prints_a_clear_message_and_exits_nonzero() {
    if std::env::var_os("LOCOREF_TRIGGER_MJ_ERROR").is_some() {
        // Child process: install the handler, then raise a MuJoCo error.
        let _model = Go2Model::load_default().unwrap();
        unsafe { mujoco_rs::mujoco_c::mju_error(c"locoref test error".as_ptr()) };
        unreachable!("MuJoCo returned from an error");
    }
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_runtime_mujoco_error_prints_a_clear_message_and_exits_nonzero",
            "--nocapture",
        ])
        .env("LOCOREF_TRIGGER_MJ_ERROR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(
        stderr.contains("fatal MuJoCo error: locoref test error"),
        "stderr: {stderr}"
    );
}
