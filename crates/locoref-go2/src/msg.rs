//! The Unitree Go2 low-level messages exactly as SDK2 declares them (`unitree_go::msg::dds_`):
//! field names, types and order of `LowCmd_`, `LowState_` and their members. Motor slots are
//! in Unitree's order (FR, FL, RR, RL × hip, thigh, calf; 12 of 20 used). See
//! `docs/go2.md` and the reference note for sources.

/// Motor slots in a low-level message (12 are the Go2's legs).
pub const NUM_MOTORS: usize = 20;
/// Bytes of `wireless_remote`.
pub const REMOTE_BYTES: usize = 40;
/// `head` of a LowCmd the robot accepts.
pub const HEAD: [u8; 2] = [0xFE, 0xEF];
/// `level_flag` of low-level control (LOWLEVEL).
pub const LEVEL_FLAG_LOW: u8 = 0xFF;
/// Motor `mode`: servo (FOC) mode.
pub const MOTOR_MODE_SERVO: u8 = 0x01;
/// Motor `mode`: stop.
pub const MOTOR_MODE_STOP: u8 = 0x00;
/// Position target that tells a motor "no position control" (PosStopF).
pub const POS_STOP_F: f32 = 2.146e9;
/// Velocity target that tells a motor "no velocity control" (VelStopF).
pub const VEL_STOP_F: f32 = 16000.0;

/// DDS type name of [`LowCmd`].
pub const LOWCMD_TYPE: &str = "unitree_go::msg::dds_::LowCmd_";
/// DDS type name of [`LowState`].
pub const LOWSTATE_TYPE: &str = "unitree_go::msg::dds_::LowState_";
/// Topic of the commands.
pub const LOWCMD_TOPIC: &str = "rt/lowcmd";
/// Topic of the 500 Hz state.
pub const LOWSTATE_TOPIC: &str = "rt/lowstate";

/// `unitree_go::msg::dds_::MotorCmd_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorCmd {
    /// 0x01 servo, 0x00 stop.
    pub mode: u8,
    /// Position target (rad).
    pub q: f32,
    /// Velocity target (rad/s).
    pub dq: f32,
    /// Feed-forward torque (N·m).
    pub tau: f32,
    /// Position gain (N·m/rad).
    pub kp: f32,
    /// Velocity gain (N·m·s/rad).
    pub kd: f32,
    /// Reserved.
    pub reserve: [u32; 3],
}

/// `unitree_go::msg::dds_::BmsCmd_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BmsCmd {
    /// Battery off request.
    pub off: u8,
    /// Reserved.
    pub reserve: [u8; 3],
}

/// `unitree_go::msg::dds_::LowCmd_`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowCmd {
    /// Frame head (0xFE, 0xEF).
    pub head: [u8; 2],
    /// 0xFF low level.
    pub level_flag: u8,
    /// Reserved.
    pub frame_reserve: u8,
    /// Serial number.
    pub sn: [u32; 2],
    /// Version.
    pub version: [u32; 2],
    /// Bandwidth.
    pub bandwidth: u16,
    /// One command per motor slot, Unitree order.
    pub motor_cmd: [MotorCmd; NUM_MOTORS],
    /// Battery command.
    pub bms_cmd: BmsCmd,
    /// Remote bytes (unused in commands).
    pub wireless_remote: [u8; REMOTE_BYTES],
    /// LEDs.
    pub led: [u8; 12],
    /// Fans.
    pub fan: [u8; 2],
    /// GPIO.
    pub gpio: u8,
    /// Reserved.
    pub reserve: u32,
    /// CRC over the C struct image (see [`crate::crc`]).
    pub crc: u32,
}

impl Default for LowCmd {
    fn default() -> Self {
        Self {
            head: [0; 2],
            level_flag: 0,
            frame_reserve: 0,
            sn: [0; 2],
            version: [0; 2],
            bandwidth: 0,
            motor_cmd: [MotorCmd::default(); NUM_MOTORS],
            bms_cmd: BmsCmd::default(),
            wireless_remote: [0; REMOTE_BYTES],
            led: [0; 12],
            fan: [0; 2],
            gpio: 0,
            reserve: 0,
            crc: 0,
        }
    }
}

impl LowCmd {
    /// The SDK examples' initial command: head, low-level flag, every motor in servo mode with
    /// the "stop" targets and zero gains (the motors apply no torque).
    pub fn initial() -> Self {
        let mut c = Self {
            head: HEAD,
            level_flag: LEVEL_FLAG_LOW,
            ..Self::default()
        };
        for m in c.motor_cmd.iter_mut() {
            m.mode = MOTOR_MODE_SERVO;
            m.q = POS_STOP_F;
            m.dq = VEL_STOP_F;
        }
        c
    }
}

/// `unitree_go::msg::dds_::IMUState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuState {
    /// Orientation (w, x, y, z), body to world.
    pub quaternion: [f32; 4],
    /// Angular velocity, body frame (rad/s).
    pub gyroscope: [f32; 3],
    /// Specific force, body frame (m/s²).
    pub accelerometer: [f32; 3],
    /// Roll, pitch, yaw (rad).
    pub rpy: [f32; 3],
    /// Temperature (°C).
    pub temperature: u8,
}

/// `unitree_go::msg::dds_::MotorState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotorState {
    /// Mode.
    pub mode: u8,
    /// Position (rad).
    pub q: f32,
    /// Velocity (rad/s).
    pub dq: f32,
    /// Acceleration (rad/s²).
    pub ddq: f32,
    /// Estimated torque (N·m).
    pub tau_est: f32,
    /// Raw position.
    pub q_raw: f32,
    /// Raw velocity.
    pub dq_raw: f32,
    /// Raw acceleration.
    pub ddq_raw: f32,
    /// Temperature (°C).
    pub temperature: u8,
    /// Lost-frame counter.
    pub lost: u32,
    /// Reserved.
    pub reserve: [u32; 2],
}

/// `unitree_go::msg::dds_::BmsState_`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BmsState {
    /// Version, high byte.
    pub version_high: u8,
    /// Version, low byte.
    pub version_low: u8,
    /// Status.
    pub status: u8,
    /// State of charge (%).
    pub soc: u8,
    /// Current (mA).
    pub current: i32,
    /// Charge cycles.
    pub cycle: u16,
    /// NTC temperatures.
    pub bq_ntc: [u8; 2],
    /// MCU NTC temperatures.
    pub mcu_ntc: [u8; 2],
    /// Cell voltages (mV).
    pub cell_vol: [u16; 15],
}

/// `unitree_go::msg::dds_::LowState_`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowState {
    /// Frame head.
    pub head: [u8; 2],
    /// Level flag.
    pub level_flag: u8,
    /// Reserved.
    pub frame_reserve: u8,
    /// Serial number.
    pub sn: [u32; 2],
    /// Version.
    pub version: [u32; 2],
    /// Bandwidth.
    pub bandwidth: u16,
    /// The IMU.
    pub imu_state: ImuState,
    /// One state per motor slot, Unitree order.
    pub motor_state: [MotorState; NUM_MOTORS],
    /// Battery.
    pub bms_state: BmsState,
    /// Foot force sensors.
    pub foot_force: [i16; 4],
    /// Estimated foot forces.
    pub foot_force_est: [i16; 4],
    /// Tick counter (ms on the robot).
    pub tick: u32,
    /// Remote-control bytes (see [`crate::joystick`]).
    pub wireless_remote: [u8; REMOTE_BYTES],
    /// Bit flags.
    pub bit_flag: u8,
    /// ADC reel.
    pub adc_reel: f32,
    /// NTC 1 temperature.
    pub temperature_ntc1: u8,
    /// NTC 2 temperature.
    pub temperature_ntc2: u8,
    /// Battery voltage (V).
    pub power_v: f32,
    /// Battery current (A).
    pub power_a: f32,
    /// Fan frequencies.
    pub fan_frequency: [u16; 4],
    /// Reserved.
    pub reserve: u32,
    /// CRC over the C struct image.
    pub crc: u32,
}

impl Default for LowState {
    fn default() -> Self {
        Self {
            head: [0; 2],
            level_flag: 0,
            frame_reserve: 0,
            sn: [0; 2],
            version: [0; 2],
            bandwidth: 0,
            imu_state: ImuState::default(),
            motor_state: [MotorState::default(); NUM_MOTORS],
            bms_state: BmsState::default(),
            foot_force: [0; 4],
            foot_force_est: [0; 4],
            tick: 0,
            wireless_remote: [0; REMOTE_BYTES],
            bit_flag: 0,
            adc_reel: 0.0,
            temperature_ntc1: 0,
            temperature_ntc2: 0,
            power_v: 0.0,
            power_a: 0.0,
            fan_frequency: [0; 4],
            reserve: 0,
            crc: 0,
        }
    }
}
