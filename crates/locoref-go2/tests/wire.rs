//! The messages' byte layouts and the CRC: SDK2's sizes and offsets, the reference note's two
//! worked CRC values, CDR round trips, and clear errors for bytes that are not a message.

#![allow(clippy::field_reassign_with_default)]

use locoref_go2::crc::{crc32_core, crc32_core_bitwise, Crc};
use locoref_go2::joystick::{Button, Remote};
use locoref_go2::msg::*;
use locoref_go2::wire::{WireError, LOWCMD_CDR_SIZE, LOWCMD_C_SIZE, LOWSTATE_C_SIZE};
use locoref_go2::{Go2Config, Message};

#[test]
fn the_crc_equals_the_two_worked_values_of_the_reference_note() {
    let mut crc = Crc::default();
    assert_eq!(crc.of(&LowCmd::default()), 0x4B5A_4880);
    // head FE EF, level_flag FF, all 20 motors mode 1, q = PosStopF, dq = VelStopF, rest 0
    let mut c = LowCmd::default();
    c.head = [0xFE, 0xEF];
    c.level_flag = 0xFF;
    for m in c.motor_cmd.iter_mut() {
        m.mode = 1;
        m.q = 2.146e9;
        m.dq = 16000.0;
    }
    assert_eq!(c, LowCmd::initial());
    assert_eq!(crc.of(&c), 0x06E5_77CD);
    crc.seal(&mut c);
    assert!(crc.check_cmd(&c));
    c.motor_cmd[3].kd = 1.0;
    assert!(!crc.check_cmd(&c), "a changed field must change the CRC");
}

#[test]
fn the_table_crc_is_the_bitwise_crc() {
    let words: Vec<u32> = (0..300u32)
        .map(|i| i.wrapping_mul(2_654_435_761).rotate_left(i % 32))
        .collect();
    assert_eq!(
        crc32_core(words.iter().copied()),
        crc32_core_bitwise(&words)
    );
}

#[test]
fn c_images_have_sdk2_sizes_and_offsets() {
    let mut img = Vec::new();
    let mut c = LowCmd::default();
    c.bms_cmd.off = 0xAB;
    c.motor_cmd[0].mode = 0xCD;
    c.crc = 0x1234_5678;
    c.c_image(&mut img);
    assert_eq!(img.len(), LOWCMD_C_SIZE);
    assert_eq!(img[24], 0xCD, "motor_cmd[0].mode at C offset 24");
    assert_eq!(img[744], 0xAB, "bms_cmd at C offset 744");
    assert_eq!(&img[808..812], &0x1234_5678u32.to_le_bytes(), "crc at 808");
    let mut s = LowState::default();
    s.tick = 0xDEAD_BEEF;
    s.bms_state.soc = 77;
    s.power_v = 1.5;
    s.crc = 7;
    s.c_image(&mut img);
    assert_eq!(img.len(), LOWSTATE_C_SIZE);
    assert_eq!(
        &img[1100..1104],
        &0xDEAD_BEEFu32.to_le_bytes(),
        "tick at 1100"
    );
    assert_eq!(img[1040 + 3], 77, "bms_state.soc at 1043");
    assert_eq!(&img[1156..1160], &1.5f32.to_le_bytes(), "power_v at 1156");
    assert_eq!(&img[1176..1180], &7u32.to_le_bytes(), "crc at 1176");
}

fn sample_state() -> LowState {
    let mut s = LowState::default();
    s.head = [0xFE, 0xEF];
    s.tick = 123_456;
    s.imu_state.quaternion = [0.9, 0.1, -0.2, 0.3];
    s.imu_state.temperature = 41;
    for (i, m) in s.motor_state.iter_mut().enumerate() {
        m.mode = 1;
        m.q = i as f32 * 0.1 - 1.0;
        m.dq = -(i as f32);
        m.tau_est = 0.5 * i as f32;
        m.temperature = 30 + i as u8;
        m.lost = i as u32 * 3;
        m.reserve = [i as u32, 9];
    }
    s.bms_state.current = -1234;
    s.bms_state.cell_vol[14] = 4100;
    s.foot_force = [1, -2, 3, -4];
    s.wireless_remote[5] = 0x42;
    s.fan_frequency = [10, 20, 30, 40];
    s.power_a = -2.25;
    s.crc = Crc::default().of(&s);
    s
}

#[test]
fn cdr_round_trips_and_places_fields_as_xcdr1() {
    let c = {
        let mut c = LowCmd::initial();
        c.motor_cmd[7].kp = 33.0;
        c.led[11] = 9;
        c.reserve = 0xFFFF_0001;
        c
    };
    let bytes = c.to_cdr();
    assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
    assert_eq!(bytes.len() - 4, LOWCMD_CDR_SIZE);
    // CDR packs motor_cmd[0].mode right after bandwidth (offset 22), unlike C (24)
    assert_eq!(bytes[4 + 22], MOTOR_MODE_SERVO);
    assert_eq!(&bytes[4 + 24..4 + 28], &POS_STOP_F.to_le_bytes());
    assert_eq!(LowCmd::from_cdr(&bytes).unwrap(), c);
    let s = sample_state();
    assert_eq!(LowState::from_cdr(&s.to_cdr()).unwrap(), s);
}

#[test]
fn bytes_that_are_not_a_message_give_errors_that_say_why() {
    let bytes = sample_state().to_cdr();
    let e = LowState::from_cdr(&bytes[..bytes.len() - 10]).unwrap_err();
    assert!(matches!(e, WireError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("LowState_"), "{e}");
    let mut long = bytes.clone();
    long.extend_from_slice(&[0; 8]);
    assert!(matches!(
        LowState::from_cdr(&long).unwrap_err(),
        WireError::Trailing { .. }
    ));
    let mut be = bytes;
    be[1] = 0;
    assert!(LowState::from_cdr(&be)
        .unwrap_err()
        .to_string()
        .contains("little-endian"));
}

#[test]
fn the_remote_decodes_buttons_and_maps_sticks_into_the_command_range() {
    let r = Remote {
        buttons: (1 << Button::A as u8) | (1 << Button::Start as u8),
        lx: -0.5,
        ly: 0.4,
        rx: 0.25,
        ry: 0.0,
        l2: 0.0,
    };
    let bytes = r.encode();
    // SDK2 layout: buttons at 2-3, lx 4-7, ly 20-23
    assert_eq!(u16::from_le_bytes([bytes[2], bytes[3]]), 0x0104);
    assert_eq!(&bytes[20..24], &0.4f32.to_le_bytes());
    let d = Remote::decode(&bytes);
    assert_eq!(d, r);
    assert!(d.held(Button::A) && d.held(Button::Start) && !d.held(Button::B));
    assert!(d.pressed(&Remote::default(), Button::A));
    assert!(
        !d.pressed(&d, Button::A),
        "a held button is not a new press"
    );
    let cfg = Go2Config::default().joystick;
    let c = d.command(&cfg);
    assert!((c.vx - 0.4 * cfg.vx_range[1]).abs() < 1e-6, "{c:?}");
    assert!(
        (c.vy - 0.5 * cfg.vy_range[1]).abs() < 1e-6,
        "left stick left is +vy"
    );
    assert!((c.yaw_rate + 0.25 * cfg.yaw_rate_range[0].abs()).abs() < 1e-6);
    let full_back = Remote {
        ly: -1.0,
        lx: 0.01,
        ..Remote::default()
    };
    let c = full_back.command(&cfg);
    assert_eq!((c.vx, c.vy), (cfg.vx_range[0], 0.0), "range end; deadband");
    let nan = Remote {
        ly: f32::NAN,
        ..Remote::default()
    };
    assert_eq!(nan.command(&cfg).vx, 0.0);
}

#[test]
fn unitree_motor_order_matches_the_models_leg_names() {
    locoref_go2::joints::mapping_matches_model().unwrap();
    assert_eq!(locoref_go2::joints::motor_name(9), "RL_hip");
    // paper leg HR (index 2) is Unitree's RR: motors 6..9
    assert_eq!(locoref_go2::joints::motor_of(3 * 2 + 1), 7);
}

#[test]
fn the_config_parses_validates_and_names_bad_fields() {
    let c = Go2Config::parse("[go2]\nwatchdog = 0.05\n[go2.joystick]\ndeadband = 0.1\n").unwrap();
    assert_eq!(c.watchdog, 0.05);
    assert_eq!(c.watchdog_ticks(), 25);
    assert_eq!(c.joystick.deadband, 0.1);
    assert_eq!(c.period, Go2Config::default().period);
    assert_eq!(Go2Config::default().watchdog_ticks(), 10);
    let e = Go2Config::parse("[go2]\nwatchdog = 0.001\n").unwrap_err();
    assert!(e.contains("go2.watchdog"), "{e}");
    let e = Go2Config::parse("[go2]\nwatchdgo = 0.1\n").unwrap_err();
    assert!(e.contains("watchdgo"), "{e}");
    let e = Go2Config::parse("[go2]\ntorque_limit = [1.0, -2.0, 3.0]\n").unwrap_err();
    assert!(e.contains("torque_limit"), "{e}");
    let shipped = Go2Config::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/go2.toml"
    )))
    .unwrap();
    assert_eq!(
        shipped,
        Go2Config::default(),
        "configs/go2.toml states the defaults"
    );
}
