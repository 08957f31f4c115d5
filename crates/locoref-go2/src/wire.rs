//! Byte layouts of the low-level messages: the XCDR1 little-endian payload that travels over
//! DDS (plain `@final` structs, no key: every primitive aligned to its size relative to the
//! start of the payload, no padding at a struct's end) and the C struct image the CRC covers
//! (members at their natural alignment, each struct padded to its alignment, padding zero).
//! Both are produced by one field walk per type, so the two layouts cannot disagree on the
//! field order.

use crate::msg::*;

/// The 4-byte encapsulation header of an XCDR1 little-endian payload (CDR_LE, no options).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Size of the C struct `LowCmd_` (bytes).
pub const LOWCMD_C_SIZE: usize = 812;
/// Size of the C struct `LowState_` (bytes).
pub const LOWSTATE_C_SIZE: usize = 1180;
/// Size of the XCDR1 body of a `LowCmd_` (bytes, without the header).
pub const LOWCMD_CDR_SIZE: usize = 808;

/// Why bytes are not a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WireError {
    /// Fewer bytes than the type needs.
    Truncated {
        /// The message type.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes given.
        have: usize,
    },
    /// More bytes than the type and CDR's final padding (at most 3) account for.
    Trailing {
        /// The message type.
        what: &'static str,
        /// Bytes the type uses.
        used: usize,
        /// Bytes given.
        have: usize,
    },
    /// An encapsulation other than CDR little-endian.
    Encapsulation([u8; 2]),
    /// A field whose bytes are not a valid value (a length beyond the bound, a string
    /// without its NUL or not UTF-8).
    Field {
        /// The message type.
        what: &'static str,
        /// Offset of the field in the body (bytes).
        offset: usize,
        /// What is wrong with it.
        problem: String,
    },
}

impl std::fmt::Display for WireError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WireError::Truncated { what, need, have } => {
                write!(f, "{what}: {have} bytes, the type needs {need}")
            }
            WireError::Trailing { what, used, have } => {
                write!(f, "{what}: {have} bytes, the type uses only {used}")
            }
            WireError::Encapsulation(e) => write!(
                f,
                "encapsulation {:02x} {:02x}: only CDR little-endian (00 01) is supported",
                e[0], e[1]
            ),
            WireError::Field {
                what,
                offset,
                problem,
            } => write!(f, "{what}: byte {offset}: {problem}"),
        }
    }
}

impl std::error::Error for WireError {}

/// A visitor of a message's fields in IDL order: encoders read them, decoders write them.
pub trait FieldVisitor {
    /// A `uint8`.
    fn u8(&mut self, x: &mut u8);
    /// A `uint16`.
    fn u16(&mut self, x: &mut u16);
    /// A `uint32`.
    fn u32(&mut self, x: &mut u32);
    /// An `int16`.
    fn i16(&mut self, x: &mut i16);
    /// An `int32`.
    fn i32(&mut self, x: &mut i32);
    /// A `float32`.
    fn f32(&mut self, x: &mut f32);
    /// A nested struct whose largest member has alignment `align` begins (C aligns it).
    fn begin_struct(&mut self, align: usize);
    /// That struct ends (C pads it to a multiple of `align`).
    fn end_struct(&mut self, align: usize);
}

/// A type whose fields can be walked in IDL order.
pub trait Fields {
    /// Largest member alignment (bytes).
    const ALIGN: usize;
    /// Visits every field in IDL order.
    fn walk<V: FieldVisitor>(&mut self, v: &mut V);
}

macro_rules! arr {
    ($v:ident, $m:ident, $a:expr) => {
        for x in $a.iter_mut() {
            $v.$m(x);
        }
    };
}

fn nested<T: Fields, V: FieldVisitor>(t: &mut T, v: &mut V) {
    v.begin_struct(T::ALIGN);
    t.walk(v);
    v.end_struct(T::ALIGN);
}

impl Fields for MotorCmd {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        v.u8(&mut self.mode);
        v.f32(&mut self.q);
        v.f32(&mut self.dq);
        v.f32(&mut self.tau);
        v.f32(&mut self.kp);
        v.f32(&mut self.kd);
        arr!(v, u32, self.reserve);
    }
}

impl Fields for BmsCmd {
    const ALIGN: usize = 1;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        v.u8(&mut self.off);
        arr!(v, u8, self.reserve);
    }
}

impl Fields for LowCmd {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        arr!(v, u8, self.head);
        v.u8(&mut self.level_flag);
        v.u8(&mut self.frame_reserve);
        arr!(v, u32, self.sn);
        arr!(v, u32, self.version);
        v.u16(&mut self.bandwidth);
        for m in self.motor_cmd.iter_mut() {
            nested(m, v);
        }
        nested(&mut self.bms_cmd, v);
        arr!(v, u8, self.wireless_remote);
        arr!(v, u8, self.led);
        arr!(v, u8, self.fan);
        v.u8(&mut self.gpio);
        v.u32(&mut self.reserve);
        v.u32(&mut self.crc);
    }
}

impl Fields for ImuState {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        arr!(v, f32, self.quaternion);
        arr!(v, f32, self.gyroscope);
        arr!(v, f32, self.accelerometer);
        arr!(v, f32, self.rpy);
        v.u8(&mut self.temperature);
    }
}

impl Fields for MotorState {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        v.u8(&mut self.mode);
        v.f32(&mut self.q);
        v.f32(&mut self.dq);
        v.f32(&mut self.ddq);
        v.f32(&mut self.tau_est);
        v.f32(&mut self.q_raw);
        v.f32(&mut self.dq_raw);
        v.f32(&mut self.ddq_raw);
        v.u8(&mut self.temperature);
        v.u32(&mut self.lost);
        arr!(v, u32, self.reserve);
    }
}

impl Fields for BmsState {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        v.u8(&mut self.version_high);
        v.u8(&mut self.version_low);
        v.u8(&mut self.status);
        v.u8(&mut self.soc);
        v.i32(&mut self.current);
        v.u16(&mut self.cycle);
        arr!(v, u8, self.bq_ntc);
        arr!(v, u8, self.mcu_ntc);
        arr!(v, u16, self.cell_vol);
    }
}

impl Fields for LowState {
    const ALIGN: usize = 4;
    fn walk<V: FieldVisitor>(&mut self, v: &mut V) {
        arr!(v, u8, self.head);
        v.u8(&mut self.level_flag);
        v.u8(&mut self.frame_reserve);
        arr!(v, u32, self.sn);
        arr!(v, u32, self.version);
        v.u16(&mut self.bandwidth);
        nested(&mut self.imu_state, v);
        for m in self.motor_state.iter_mut() {
            nested(m, v);
        }
        nested(&mut self.bms_state, v);
        arr!(v, i16, self.foot_force);
        arr!(v, i16, self.foot_force_est);
        v.u32(&mut self.tick);
        arr!(v, u8, self.wireless_remote);
        v.u8(&mut self.bit_flag);
        v.f32(&mut self.adc_reel);
        v.u8(&mut self.temperature_ntc1);
        v.u8(&mut self.temperature_ntc2);
        v.f32(&mut self.power_v);
        v.f32(&mut self.power_a);
        arr!(v, u16, self.fan_frequency);
        v.u32(&mut self.reserve);
        v.u32(&mut self.crc);
    }
}

/// Whether a layout pads nested structs (C) or not (CDR).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layout {
    Cdr,
    C,
}

/// Writes fields into a byte buffer (cleared first) in one layout.
struct Writer<'a> {
    out: &'a mut Vec<u8>,
    layout: Layout,
}

impl Writer<'_> {
    fn align(&mut self, a: usize) {
        while !self.out.len().is_multiple_of(a) {
            self.out.push(0);
        }
    }
    fn put<const N: usize>(&mut self, b: [u8; N]) {
        self.align(N);
        self.out.extend_from_slice(&b);
    }
}

impl FieldVisitor for Writer<'_> {
    fn u8(&mut self, x: &mut u8) {
        self.put([*x]);
    }
    fn u16(&mut self, x: &mut u16) {
        self.put(x.to_le_bytes());
    }
    fn u32(&mut self, x: &mut u32) {
        self.put(x.to_le_bytes());
    }
    fn i16(&mut self, x: &mut i16) {
        self.put(x.to_le_bytes());
    }
    fn i32(&mut self, x: &mut i32) {
        self.put(x.to_le_bytes());
    }
    fn f32(&mut self, x: &mut f32) {
        self.put(x.to_le_bytes());
    }
    fn begin_struct(&mut self, align: usize) {
        if self.layout == Layout::C {
            self.align(align);
        }
    }
    fn end_struct(&mut self, align: usize) {
        if self.layout == Layout::C {
            self.align(align);
        }
    }
}

/// Reads fields from CDR bytes; remembers the first shortfall.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    short: Option<usize>,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let start = self.pos.div_ceil(N) * N;
        let end = start + N;
        self.pos = end;
        match self.bytes.get(start..end) {
            Some(s) => s.try_into().unwrap_or([0; N]),
            None => {
                self.short.get_or_insert(end);
                [0; N]
            }
        }
    }
}

impl FieldVisitor for Reader<'_> {
    fn u8(&mut self, x: &mut u8) {
        *x = self.take::<1>()[0];
    }
    fn u16(&mut self, x: &mut u16) {
        *x = u16::from_le_bytes(self.take());
    }
    fn u32(&mut self, x: &mut u32) {
        *x = u32::from_le_bytes(self.take());
    }
    fn i16(&mut self, x: &mut i16) {
        *x = i16::from_le_bytes(self.take());
    }
    fn i32(&mut self, x: &mut i32) {
        *x = i32::from_le_bytes(self.take());
    }
    fn f32(&mut self, x: &mut f32) {
        *x = f32::from_le_bytes(self.take());
    }
    fn begin_struct(&mut self, _align: usize) {}
    fn end_struct(&mut self, _align: usize) {}
}

/// A message with its CDR and C layouts.
pub trait Message: Fields + Copy + Default {
    /// The type's name in errors.
    const NAME: &'static str;

    /// Appends the XCDR1 body (no encapsulation header) to `out` (cleared first).
    fn encode_cdr_body(&self, out: &mut Vec<u8>) {
        out.clear();
        let mut m = *self;
        m.walk(&mut Writer {
            out,
            layout: Layout::Cdr,
        });
    }

    /// The XCDR1 payload with its encapsulation header.
    fn to_cdr(&self) -> Vec<u8> {
        let mut body = Vec::new();
        self.encode_cdr_body(&mut body);
        let mut out = CDR_LE_HEADER.to_vec();
        out.extend_from_slice(&body);
        out
    }

    /// Decodes an XCDR1 little-endian body (no header); up to 3 bytes of final padding are
    /// accepted, anything else that does not fit the type is an error.
    fn decode_cdr_body(bytes: &[u8]) -> Result<Self, WireError> {
        let mut m = Self::default();
        let mut r = Reader {
            bytes,
            pos: 0,
            short: None,
        };
        m.walk(&mut r);
        if let Some(need) = r.short {
            return Err(WireError::Truncated {
                what: Self::NAME,
                need,
                have: bytes.len(),
            });
        }
        if bytes.len() > r.pos.div_ceil(4) * 4 {
            return Err(WireError::Trailing {
                what: Self::NAME,
                used: r.pos,
                have: bytes.len(),
            });
        }
        Ok(m)
    }

    /// Decodes a payload with its encapsulation header.
    fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        if bytes.len() < 4 {
            return Err(WireError::Truncated {
                what: Self::NAME,
                need: 4,
                have: bytes.len(),
            });
        }
        if bytes[0..2] != CDR_LE_HEADER[0..2] {
            return Err(WireError::Encapsulation([bytes[0], bytes[1]]));
        }
        Self::decode_cdr_body(&bytes[4..])
    }

    /// The C struct image (little-endian, padding zero) into `out` (cleared first).
    fn c_image(&self, out: &mut Vec<u8>) {
        out.clear();
        let mut m = *self;
        let mut w = Writer {
            out,
            layout: Layout::C,
        };
        m.walk(&mut w);
        w.align(Self::ALIGN);
    }
}

impl Message for LowCmd {
    const NAME: &'static str = "LowCmd_";
}

impl Message for LowState {
    const NAME: &'static str = "LowState_";
}
