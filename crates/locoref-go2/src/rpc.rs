//! Unitree's request/response RPC over DDS (`unitree_api::msg::dds_::Request_` and
//! `Response_`, as unitree_sdk2_python's generated IDL declares them) and the one service
//! locoref calls: the motion switcher, which releases the Go2's own locomotion ("sport mode")
//! so that low-level commands are the only ones the motors get.
//!
//! A call publishes a `Request_` on `rt/api/<service>/request` with a fresh identity id and
//! waits for the `Response_` on `rt/api/<service>/response` that carries the same id; the
//! service's answer is `status.code` (0: success) and a JSON string (`data`).

use crate::wire::WireError;

/// The motion switcher's request topic.
pub const MOTION_SWITCHER_REQUEST_TOPIC: &str = "rt/api/motion_switcher/request";
/// The motion switcher's response topic.
pub const MOTION_SWITCHER_RESPONSE_TOPIC: &str = "rt/api/motion_switcher/response";
/// DDS type name of a request.
pub const REQUEST_TYPE: &str = "unitree_api::msg::dds_::Request_";
/// DDS type name of a response.
pub const RESPONSE_TYPE: &str = "unitree_api::msg::dds_::Response_";
/// The motion switcher's API version (SDK2: MOTION_SWITCHER_API_VERSION).
pub const MOTION_SWITCHER_API_VERSION: &str = "1.0.0.1";
/// API id: which mode is active (`data`: `{"form": ..., "name": ...}`, `name` empty: none).
pub const API_CHECK_MODE: i64 = 1001;
/// API id: select a mode by name.
pub const API_SELECT_MODE: i64 = 1002;
/// API id: release the active mode.
pub const API_RELEASE_MODE: i64 = 1003;
/// Longest string or byte sequence a decoded message may carry (bytes); a length field that
/// claims more is refused before anything is allocated.
pub const MAX_FIELD_BYTES: usize = 1 << 20;

/// `Request_`: header (identity, lease, policy), `parameter` (JSON text), `binary`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Request {
    /// `header.identity.id`: the call's id, echoed by the response.
    pub id: i64,
    /// `header.identity.api_id`.
    pub api_id: i64,
    /// `header.lease.id` (0: no lease).
    pub lease: i64,
    /// `header.policy.priority`.
    pub priority: i32,
    /// `header.policy.noreply`: the service sends no response.
    pub noreply: bool,
    /// The call's parameters (JSON text; `{}` for none).
    pub parameter: String,
    /// Binary parameters.
    pub binary: Vec<u8>,
}

/// `Response_`: header (identity, status), `data` (JSON text), `binary`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Response {
    /// `header.identity.id`: the id of the request answered.
    pub id: i64,
    /// `header.identity.api_id`.
    pub api_id: i64,
    /// `header.status.code` (0: success).
    pub code: i32,
    /// The answer (JSON text).
    pub data: String,
    /// Binary answer.
    pub binary: Vec<u8>,
}

/// XCDR1 little-endian writer: primitives aligned to their size from the body's start.
struct Out<'a>(&'a mut Vec<u8>);

impl Out<'_> {
    fn align(&mut self, a: usize) {
        while !self.0.len().is_multiple_of(a) {
            self.0.push(0);
        }
    }
    fn i64(&mut self, x: i64) {
        self.align(8);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn i32(&mut self, x: i32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u32(&mut self, x: u32) {
        self.align(4);
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn bool(&mut self, x: bool) {
        self.0.push(x as u8);
    }
    /// A CDR string: length including the terminating NUL, the bytes, the NUL.
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
    }
}

/// XCDR1 little-endian reader that refuses, rather than trusts, what the bytes claim.
struct In<'a> {
    what: &'static str,
    bytes: &'a [u8],
    pos: usize,
}

impl In<'_> {
    fn take(&mut self, n: usize, align: usize) -> Result<&[u8], WireError> {
        let start = self.pos.div_ceil(align) * align;
        let end = start.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(WireError::Truncated {
                what: self.what,
                need: start.saturating_add(n),
                have: self.bytes.len(),
            });
        };
        self.pos = end;
        Ok(&self.bytes[start..end])
    }
    fn i64(&mut self) -> Result<i64, WireError> {
        Ok(i64::from_le_bytes(self.take(8, 8)?.try_into().unwrap()))
    }
    fn i32(&mut self) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.take(4, 4)?.try_into().unwrap()))
    }
    fn u32(&mut self) -> Result<u32, WireError> {
        Ok(u32::from_le_bytes(self.take(4, 4)?.try_into().unwrap()))
    }
    fn bool(&mut self) -> Result<bool, WireError> {
        Ok(self.take(1, 1)?[0] != 0)
    }
    fn len(&mut self) -> Result<usize, WireError> {
        let n = self.u32()? as usize;
        if n > MAX_FIELD_BYTES {
            return Err(WireError::Field {
                what: self.what,
                offset: self.pos - 4,
                problem: format!("a length of {n} bytes (at most {MAX_FIELD_BYTES})"),
            });
        }
        Ok(n)
    }
    fn string(&mut self) -> Result<String, WireError> {
        let at = self.pos;
        let n = self.len()?;
        let b = self.take(n, 1)?;
        let text = match b.split_last() {
            Some((0, text)) => text,
            _ => {
                return Err(WireError::Field {
                    what: self.what,
                    offset: at,
                    problem: "a string without its terminating NUL".into(),
                })
            }
        };
        String::from_utf8(text.to_vec()).map_err(|_| WireError::Field {
            what: self.what,
            offset: at,
            problem: "a string that is not UTF-8".into(),
        })
    }
    fn bytes(&mut self) -> Result<Vec<u8>, WireError> {
        let n = self.len()?;
        Ok(self.take(n, 1)?.to_vec())
    }
    fn finish(self) -> Result<(), WireError> {
        if self.bytes.len() > self.pos.div_ceil(4) * 4 {
            return Err(WireError::Trailing {
                what: self.what,
                used: self.pos,
                have: self.bytes.len(),
            });
        }
        Ok(())
    }
}

impl Request {
    /// A call of `api_id` with JSON `parameter`, as SDK2's clients make it: no lease,
    /// priority 0, a reply wanted.
    pub fn call(id: i64, api_id: i64, parameter: &str) -> Self {
        Request {
            id,
            api_id,
            parameter: parameter.into(),
            ..Default::default()
        }
    }

    /// The XCDR1 body (no encapsulation header).
    pub fn to_cdr_body(&self) -> Vec<u8> {
        let mut v = Vec::new();
        let mut o = Out(&mut v);
        o.i64(self.id);
        o.i64(self.api_id);
        o.i64(self.lease);
        o.i32(self.priority);
        o.bool(self.noreply);
        o.string(&self.parameter);
        o.bytes(&self.binary);
        v
    }

    /// Decodes an XCDR1 body; lengths are checked against the bytes before allocating.
    pub fn from_cdr_body(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = In {
            what: "Request_",
            bytes,
            pos: 0,
        };
        let m = Request {
            id: r.i64()?,
            api_id: r.i64()?,
            lease: r.i64()?,
            priority: r.i32()?,
            noreply: r.bool()?,
            parameter: r.string()?,
            binary: r.bytes()?,
        };
        r.finish()?;
        Ok(m)
    }
}

impl Response {
    /// The XCDR1 body (no encapsulation header).
    pub fn to_cdr_body(&self) -> Vec<u8> {
        let mut v = Vec::new();
        let mut o = Out(&mut v);
        o.i64(self.id);
        o.i64(self.api_id);
        o.i32(self.code);
        o.string(&self.data);
        o.bytes(&self.binary);
        v
    }

    /// Decodes an XCDR1 body; lengths are checked against the bytes before allocating.
    pub fn from_cdr_body(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = In {
            what: "Response_",
            bytes,
            pos: 0,
        };
        let m = Response {
            id: r.i64()?,
            api_id: r.i64()?,
            code: r.i32()?,
            data: r.string()?,
            binary: r.bytes()?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// The mode CheckMode reports: `name` empty when no mode holds the motors.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ActiveMode {
    /// The robot form the service reports.
    pub form: String,
    /// The active mode's name ("" when none).
    pub name: String,
}

impl ActiveMode {
    /// Reads CheckMode's `data` (`{"form": "...", "name": "..."}`).
    pub fn parse(data: &str) -> Result<Self, String> {
        let v: serde_json::Value = serde_json::from_str(data)
            .map_err(|e| format!("CheckMode answered {data:?}, not JSON: {e}"))?;
        let field = |k: &str| match &v[k] {
            serde_json::Value::String(s) => Ok(s.clone()),
            serde_json::Value::Null => Ok(String::new()),
            other => Err(format!(
                "CheckMode answered {data:?}: `{k}` is {other}, expected a string"
            )),
        };
        Ok(ActiveMode {
            form: field("form")?,
            name: field("name")?,
        })
    }
}

/// How a release of the sport mode ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Release {
    /// No motion switcher answered within the timeout (a simulator, or the service is off).
    NoService,
    /// No mode was active.
    NothingActive,
    /// The mode of this name was active and is released.
    Released(String),
}

impl Release {
    /// One line for a person.
    pub fn text(&self) -> String {
        match self {
            Release::NoService => "no motion switcher answered: nothing to release (the \
                                   simulator has none; on a robot, check that the sport mode \
                                   is off)"
                .into(),
            Release::NothingActive => "motion switcher: no mode active".into(),
            Release::Released(n) => format!("motion switcher: mode {n:?} released"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_has_the_xcdr1_layout_of_unitrees_idl() {
        let r = Request::call(0x0102, API_RELEASE_MODE, "{}");
        let b = r.to_cdr_body();
        // identity.id, identity.api_id, lease.id: three int64 at 0, 8, 16
        assert_eq!(&b[0..8], &0x0102i64.to_le_bytes());
        assert_eq!(&b[8..16], &1003i64.to_le_bytes());
        assert_eq!(&b[16..24], &[0; 8]);
        // policy.priority int32 at 24, policy.noreply bool at 28
        assert_eq!(&b[24..28], &[0; 4]);
        assert_eq!(b[28], 0);
        // parameter: length 3 (with NUL) at 32 (aligned to 4), "{}\0"
        assert_eq!(&b[32..36], &3u32.to_le_bytes());
        assert_eq!(&b[36..39], b"{}\0");
        // binary: empty sequence at 40
        assert_eq!(&b[40..44], &0u32.to_le_bytes());
        assert_eq!(b.len(), 44);
        assert_eq!(Request::from_cdr_body(&b).unwrap(), r);
    }

    #[test]
    fn responses_round_trip_and_hostile_lengths_are_refused_before_allocating() {
        let r = Response {
            id: -7,
            api_id: API_CHECK_MODE,
            code: 0,
            data: r#"{"form":"0","name":"normal"}"#.into(),
            binary: vec![1, 2, 3],
        };
        let b = r.to_cdr_body();
        assert_eq!(Response::from_cdr_body(&b).unwrap(), r);
        // every truncation is an error, never a panic
        for n in 0..b.len() - 3 {
            assert!(Response::from_cdr_body(&b[..n]).is_err(), "{n} bytes");
        }
        // a string length claiming 4 GB
        let mut big = b.clone();
        big[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = Response::from_cdr_body(&big).unwrap_err().to_string();
        assert!(e.contains("Response_") && e.contains("byte 20"), "{e}");
        // a string without its NUL
        let mut nonul = b.clone();
        let len = u32::from_le_bytes(b[20..24].try_into().unwrap()) as usize;
        nonul[24 + len - 1] = b'x';
        assert!(Response::from_cdr_body(&nonul)
            .unwrap_err()
            .to_string()
            .contains("NUL"));
    }

    #[test]
    fn check_mode_data_is_read_as_the_sdk_writes_it() {
        let m = ActiveMode::parse(r#"{"form":"0","name":"normal"}"#).unwrap();
        assert_eq!((m.form.as_str(), m.name.as_str()), ("0", "normal"));
        assert_eq!(
            ActiveMode::parse(r#"{"form":"0","name":""}"#).unwrap().name,
            ""
        );
        assert!(ActiveMode::parse("nope").unwrap_err().contains("not JSON"));
        assert!(ActiveMode::parse(r#"{"name":3}"#)
            .unwrap_err()
            .contains("expected a string"));
    }
}
