//! The CRC the Go2 checks on `LowCmd_` (and sets on `LowState_`): SDK2's `crc32_core` over the
//! C struct image's 32-bit little-endian words, all but the last (the `crc` field itself):
//! polynomial 0x04C11DB7, initial value 0xFFFFFFFF, each word fed most significant bit first,
//! no reflection, no final XOR.

use crate::msg::{LowCmd, LowState};
use crate::wire::Message;

/// The CRC polynomial.
pub const POLY: u32 = 0x04C1_1DB7;
/// The initial register.
pub const INIT: u32 = 0xFFFF_FFFF;

const fn table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u32) << 24;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x8000_0000 != 0 {
                (c << 1) ^ POLY
            } else {
                c << 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static TABLE: [u32; 256] = table();

/// `crc32_core` over `words` (each processed MSB first).
pub fn crc32_core(words: impl IntoIterator<Item = u32>) -> u32 {
    let mut crc = INIT;
    for w in words {
        for b in w.to_be_bytes() {
            crc = (crc << 8) ^ TABLE[((crc >> 24) as u8 ^ b) as usize];
        }
    }
    crc
}

/// The bit-by-bit definition (SDK2's loop), kept to check the table.
pub fn crc32_core_bitwise(words: &[u32]) -> u32 {
    let mut crc = INIT;
    for &data in words {
        let mut xbit = 1u32 << 31;
        for _ in 0..32 {
            if crc & 0x8000_0000 != 0 {
                crc <<= 1;
                crc ^= POLY;
            } else {
                crc <<= 1;
            }
            if data & xbit != 0 {
                crc ^= POLY;
            }
            xbit >>= 1;
        }
    }
    crc
}

/// The CRC of a C struct image: every little-endian word but the last.
pub fn image_crc(image: &[u8]) -> u32 {
    let n = image.len() / 4 - 1;
    crc32_core(
        image[..4 * n]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
    )
}

/// A CRC computer with its own scratch image (no allocation after the first message).
#[derive(Debug, Default)]
pub struct Crc {
    image: Vec<u8>,
}

impl Crc {
    /// The CRC a message must carry.
    pub fn of<M: Message>(&mut self, m: &M) -> u32 {
        m.c_image(&mut self.image);
        image_crc(&self.image)
    }

    /// Sets `cmd.crc`.
    pub fn seal(&mut self, cmd: &mut LowCmd) {
        cmd.crc = self.of(cmd);
    }

    /// Whether `state.crc` is right.
    pub fn check_state(&mut self, state: &LowState) -> bool {
        self.of(state) == state.crc
    }

    /// Whether `cmd.crc` is right.
    pub fn check_cmd(&mut self, cmd: &LowCmd) -> bool {
        self.of(cmd) == cmd.crc
    }
}
