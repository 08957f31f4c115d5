//! The Unitree remote as it arrives in `LowState.wireless_remote` (SDK2's `REMOTE_DATA_RX`):
//! bytes 2–3 the buttons (u16 little-endian, bit 0 R1 … bit 15 Left), then little-endian f32
//! sticks lx (4–7), rx (8–11), ry (12–15), L2 (16–19), ly (20–23).

use crate::config::JoystickConfig;
use crate::msg::REMOTE_BYTES;
use locoref_control::Command;

/// A button of the remote, by its bit in the button word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Button {
    /// R1.
    R1 = 0,
    /// L1.
    L1 = 1,
    /// Start.
    Start = 2,
    /// Select.
    Select = 3,
    /// R2.
    R2 = 4,
    /// L2.
    L2 = 5,
    /// F1.
    F1 = 6,
    /// F2.
    F2 = 7,
    /// A.
    A = 8,
    /// B.
    B = 9,
    /// X.
    X = 10,
    /// Y.
    Y = 11,
    /// Up.
    Up = 12,
    /// Right.
    Right = 13,
    /// Down.
    Down = 14,
    /// Left.
    Left = 15,
}

/// One decoded remote frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Remote {
    /// The button word (bit per [`Button`]).
    pub buttons: u16,
    /// Left stick x (right positive), −1..1.
    pub lx: f32,
    /// Left stick y (forward positive), −1..1.
    pub ly: f32,
    /// Right stick x, −1..1.
    pub rx: f32,
    /// Right stick y, −1..1.
    pub ry: f32,
    /// L2 trigger (analog).
    pub l2: f32,
}

fn f32_at(b: &[u8; REMOTE_BYTES], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

impl Remote {
    /// Decodes the 40 bytes.
    pub fn decode(b: &[u8; REMOTE_BYTES]) -> Self {
        Self {
            buttons: u16::from_le_bytes([b[2], b[3]]),
            lx: f32_at(b, 4),
            rx: f32_at(b, 8),
            ry: f32_at(b, 12),
            l2: f32_at(b, 16),
            ly: f32_at(b, 20),
        }
    }

    /// Encodes into the 40 bytes (head and unused bytes zero): what a remote (or the
    /// simulator stand-in) sends.
    pub fn encode(&self) -> [u8; REMOTE_BYTES] {
        let mut b = [0u8; REMOTE_BYTES];
        b[2..4].copy_from_slice(&self.buttons.to_le_bytes());
        for (at, v) in [
            (4, self.lx),
            (8, self.rx),
            (12, self.ry),
            (16, self.l2),
            (20, self.ly),
        ] {
            b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Whether `button` is held.
    pub fn held(&self, button: Button) -> bool {
        self.buttons & (1 << button as u8) != 0
    }

    /// Whether `button` is held now and was not in `previous` (a press).
    pub fn pressed(&self, previous: &Remote, button: Button) -> bool {
        self.held(button) && !previous.held(button)
    }

    /// The velocity command of the sticks: left stick forward/back → vx, left stick
    /// left/right → vy (left positive), right stick left/right → yaw rate (left positive);
    /// a deflection s ∈ [−1, 1] gives s × the end of the configured range on its side (the
    /// two sides may differ), 0 within the deadband; non-finite values give 0.
    pub fn command(&self, cfg: &JoystickConfig) -> Command {
        let axis = |s: f32, [lo, hi]: [f64; 2]| -> f64 {
            let s = s as f64;
            if !s.is_finite() || s.abs() <= cfg.deadband {
                return 0.0;
            }
            let mag = s.abs().min(1.0);
            if s > 0.0 {
                mag * hi
            } else {
                -mag * lo.abs()
            }
        };
        Command {
            vx: axis(self.ly, cfg.vx_range),
            vy: axis(-self.lx, cfg.vy_range),
            yaw_rate: axis(-self.rx, cfg.yaw_rate_range),
        }
    }
}
