//! The DDS side (rustdds, pure Rust): a participant on one network interface and domain that
//! subscribes `rt/lowstate` and publishes `rt/lowcmd` with SDK2's type names, as plain no-key
//! XCDR1 little-endian payloads encoded by [`crate::wire`]. QoS as Cyclone's defaults, which
//! the SDK's Python side uses: the writer reliable, keep-last 1; the reader best-effort,
//! keep-last `state_queue` (every LowState that arrived between two polls is used).

use crate::msg::{LowCmd, LowState, LOWCMD_TOPIC, LOWCMD_TYPE, LOWSTATE_TOPIC, LOWSTATE_TYPE};
use crate::rpc::{
    ActiveMode, Release, Request, Response, API_CHECK_MODE, API_RELEASE_MODE,
    MOTION_SWITCHER_REQUEST_TOPIC, MOTION_SWITCHER_RESPONSE_TOPIC, REQUEST_TYPE, RESPONSE_TYPE,
};
use crate::wire::{Message, WireError};
use rustdds::no_key::{
    DataWriter, Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter, SimpleDataReader,
};
use rustdds::policy::{History, Reliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, TopicKind,
};
use std::marker::PhantomData;
use std::net::{IpAddr, Ipv4Addr};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// A DDS sample as its XCDR1 little-endian body (no encapsulation header): what the one
/// rustdds adapter, [`CdrAdapter`], needs of LowCmd, LowState and the RPC's Request/Response.
pub trait CdrBody: Sized + 'static {
    /// The XCDR1 body.
    fn cdr_body(&self) -> Vec<u8>;
    /// Decodes an XCDR1 body.
    fn from_cdr(bytes: &[u8]) -> Result<Self, WireError>;
}

/// The body of a fixed-layout message ([`Message`]).
fn message_body<M: Message>(m: &M) -> Vec<u8> {
    let mut body = Vec::new();
    m.encode_cdr_body(&mut body);
    body
}

/// `impl CdrBody for T` from its body encoder and decoder.
macro_rules! cdr_body {
    ($t:ty, $body:expr, $decode:expr) => {
        impl CdrBody for $t {
            fn cdr_body(&self) -> Vec<u8> {
                $body(self)
            }
            fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
                $decode(bytes)
            }
        }
    };
}

cdr_body!(LowCmd, message_body, LowCmd::decode_cdr_body);
cdr_body!(LowState, message_body, LowState::decode_cdr_body);
cdr_body!(Request, Request::to_cdr_body, Request::from_cdr_body);
cdr_body!(Response, Response::to_cdr_body, Response::from_cdr_body);

/// rustdds adapter: a [`CdrBody`]'s own codec, CDR little endian only.
pub struct CdrAdapter<M>(PhantomData<M>);

/// The decoder of [`CdrAdapter`].
pub struct CdrDecoder<M>(PhantomData<M>);

impl<M> Clone for CdrDecoder<M> {
    fn clone(&self) -> Self {
        Self(PhantomData)
    }
}

impl<M: CdrBody> SerializerAdapter<M> for CdrAdapter<M> {
    type Error = WireError;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &M) -> Result<bytes::Bytes, WireError> {
        Ok(bytes::Bytes::from(value.cdr_body()))
    }
}

const ENCODINGS: [RepresentationIdentifier; 1] = [RepresentationIdentifier::CDR_LE];

impl<M: CdrBody> DeserializerAdapter<M> for CdrAdapter<M> {
    type Error = WireError;
    type Decoded = M;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: M) -> M {
        decoded
    }
}

impl<'de, M: CdrBody> Decode<'de, M> for CdrDecoder<M> {
    type Error = WireError;
    fn decode_bytes(
        self,
        input: &'de [u8],
        _enc: RepresentationIdentifier,
    ) -> Result<M, WireError> {
        M::from_cdr(input)
    }
}

impl<M: CdrBody> DefaultDecoder<M> for CdrAdapter<M> {
    type Decoder = CdrDecoder<M>;
    const DECODER: Self::Decoder = CdrDecoder(PhantomData);
}

/// The IPv4 address of network interface `name` ("lo", "eth0", …), or `name` itself if it
/// is an address.
pub fn interface_address(name: &str) -> Result<IpAddr, String> {
    if let Ok(a) = name.parse::<IpAddr>() {
        return Ok(a);
    }
    let mut found = None;
    let mut names = Vec::new();
    // SAFETY: getifaddrs fills a linked list that freeifaddrs releases; every pointer is
    // checked for null before it is read.
    unsafe {
        let mut head: *mut libc::ifaddrs = std::ptr::null_mut();
        if libc::getifaddrs(&mut head) != 0 {
            return Err(format!(
                "cannot list the network interfaces: {}",
                std::io::Error::last_os_error()
            ));
        }
        let mut p = head;
        while !p.is_null() {
            let ifa = &*p;
            if !ifa.ifa_addr.is_null() && (*ifa.ifa_addr).sa_family as i32 == libc::AF_INET {
                let n = std::ffi::CStr::from_ptr(ifa.ifa_name)
                    .to_string_lossy()
                    .to_string();
                let sin = &*(ifa.ifa_addr as *const libc::sockaddr_in);
                let ip = Ipv4Addr::from(u32::from_be(sin.sin_addr.s_addr));
                if n == name && found.is_none() {
                    found = Some(IpAddr::V4(ip));
                }
                names.push(format!("{n} ({ip})"));
            }
            p = ifa.ifa_next;
        }
        libc::freeifaddrs(head);
    }
    found.ok_or_else(|| {
        format!(
            "no network interface {name:?} with an IPv4 address; there are: {}",
            names.join(", ")
        )
    })
}

/// One LowState as it came off the wire.
pub struct Received {
    /// The message, or why its bytes were not one.
    pub state: Result<LowState, String>,
    /// The writer's source timestamp (s since the Unix epoch), if it sent one.
    pub source_time: Option<f64>,
}

/// The participant, the LowState reader and the LowCmd writer.
pub struct Transport {
    reader: SimpleDataReader<LowState, CdrAdapter<LowState>>,
    writer: DataWriter<LowCmd, CdrAdapter<LowCmd>>,
    _participant: DomainParticipant,
}

fn ticks_to_seconds(t: u64) -> f64 {
    (t >> 32) as f64 + (t & 0xFFFF_FFFF) as f64 / 4_294_967_296.0
}

impl Transport {
    /// Joins `domain` on the interface `interface` (a name or an address).
    pub fn open(domain: u16, interface: &str, state_queue: usize) -> Result<Self, String> {
        let addr = interface_address(interface)?;
        let participant = DomainParticipantBuilder::new(domain)
            .with_only_networks([addr])
            .build()
            .map_err(|e| format!("DDS participant on domain {domain}, {interface}: {e:?}"))?;
        let reliable = QosPolicyBuilder::new()
            .reliability(Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(100),
            })
            .history(History::KeepLast { depth: 1 })
            .build();
        let best_effort: QosPolicies = QosPolicyBuilder::new()
            .reliability(Reliability::BestEffort)
            .history(History::KeepLast {
                depth: state_queue.clamp(1, i32::MAX as usize) as i32,
            })
            .build();
        let e = |what: &str, e: &dyn std::fmt::Debug| format!("DDS {what}: {e:?}");
        let state_topic = participant
            .create_topic(
                LOWSTATE_TOPIC.into(),
                LOWSTATE_TYPE.into(),
                &best_effort,
                TopicKind::NoKey,
            )
            .map_err(|x| e("topic rt/lowstate", &x))?;
        let cmd_topic = participant
            .create_topic(
                LOWCMD_TOPIC.into(),
                LOWCMD_TYPE.into(),
                &reliable,
                TopicKind::NoKey,
            )
            .map_err(|x| e("topic rt/lowcmd", &x))?;
        let subscriber = participant
            .create_subscriber(&best_effort)
            .map_err(|x| e("subscriber", &x))?;
        let reader = subscriber
            .create_simple_datareader_no_key::<LowState, CdrAdapter<LowState>>(
                &state_topic,
                Some(best_effort),
            )
            .map_err(|x| e("reader", &x))?;
        let publisher = participant
            .create_publisher(&reliable)
            .map_err(|x| e("publisher", &x))?;
        let writer = publisher
            .create_datawriter_no_key::<LowCmd, CdrAdapter<LowCmd>>(&cmd_topic, Some(reliable))
            .map_err(|x| e("writer", &x))?;
        Ok(Self {
            reader,
            writer,
            _participant: participant,
        })
    }

    /// Hands every LowState that arrived since the last call to `f`, oldest first.
    pub fn poll(&self, mut f: impl FnMut(Received)) {
        self.reader.drain_read_notifications();
        loop {
            match self.reader.try_take_one() {
                Ok(Some(cc)) => {
                    let source_time = cc
                        .source_timestamp()
                        .map(|t| ticks_to_seconds(t.to_ticks()));
                    f(Received {
                        state: Ok(cc.into_value()),
                        source_time,
                    })
                }
                Ok(None) => break,
                Err(e) => f(Received {
                    state: Err(format!("{e:?}")),
                    source_time: None,
                }),
            }
        }
    }

    /// Publishes one LowCmd.
    pub fn send(&self, cmd: &LowCmd) -> Result<(), String> {
        self.writer
            .write(*cmd, None)
            .map_err(|e| format!("DDS write rt/lowcmd: {e:?}"))
    }
}

/// Why a call got no answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CallError {
    /// No response with the request's id within the timeout.
    Timeout,
    /// The DDS layer failed.
    Dds(String),
}

/// A client of the motion switcher service (`rt/api/motion_switcher/*`), as SDK2's
/// `MotionSwitcherClient` calls it.
pub struct MotionSwitcher {
    writer: DataWriter<Request, CdrAdapter<Request>>,
    reader: SimpleDataReader<Response, CdrAdapter<Response>>,
    next_id: i64,
}

impl MotionSwitcher {
    /// Creates the request writer and response reader on `participant`.
    pub fn open(participant: &DomainParticipant) -> Result<Self, String> {
        let e = |what: &str, e: &dyn std::fmt::Debug| format!("DDS motion switcher {what}: {e:?}");
        let reliable = QosPolicyBuilder::new()
            .reliability(Reliability::Reliable {
                max_blocking_time: rustdds::Duration::from_millis(100),
            })
            .history(History::KeepLast { depth: 10 })
            .build();
        let req = participant
            .create_topic(
                MOTION_SWITCHER_REQUEST_TOPIC.into(),
                REQUEST_TYPE.into(),
                &reliable,
                TopicKind::NoKey,
            )
            .map_err(|x| e("request topic", &x))?;
        let res = participant
            .create_topic(
                MOTION_SWITCHER_RESPONSE_TOPIC.into(),
                RESPONSE_TYPE.into(),
                &reliable,
                TopicKind::NoKey,
            )
            .map_err(|x| e("response topic", &x))?;
        let writer = participant
            .create_publisher(&reliable)
            .map_err(|x| e("publisher", &x))?
            .create_datawriter_no_key::<Request, CdrAdapter<Request>>(&req, Some(reliable.clone()))
            .map_err(|x| e("writer", &x))?;
        let reader = participant
            .create_subscriber(&reliable)
            .map_err(|x| e("subscriber", &x))?
            .create_simple_datareader_no_key::<Response, CdrAdapter<Response>>(&res, Some(reliable))
            .map_err(|x| e("reader", &x))?;
        let next_id = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(1, |d| d.as_nanos() as i64);
        Ok(Self {
            writer,
            reader,
            next_id,
        })
    }

    /// Calls `api_id` with JSON `parameter` and waits up to `timeout` for its answer; the
    /// request is repeated every `resend` while unanswered (discovery may still be under way).
    pub fn call(
        &mut self,
        api_id: i64,
        parameter: &str,
        timeout: Duration,
        resend: Duration,
    ) -> Result<Response, CallError> {
        self.next_id += 1;
        let req = Request::call(self.next_id, api_id, parameter);
        let t0 = Instant::now();
        let mut sent: Option<Instant> = None;
        while t0.elapsed() < timeout {
            if sent.is_none_or(|s| s.elapsed() >= resend) {
                self.writer.write(req.clone(), None).map_err(|e| {
                    CallError::Dds(format!("write {MOTION_SWITCHER_REQUEST_TOPIC}: {e:?}"))
                })?;
                sent = Some(Instant::now());
            }
            self.reader.drain_read_notifications();
            while let Ok(Some(r)) = self.reader.try_take_one() {
                let r = r.into_value();
                if r.id == req.id && r.api_id == api_id {
                    return Ok(r);
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(CallError::Timeout)
    }

    /// The active mode (CheckMode), or `None` when no service answered.
    pub fn check_mode(&mut self, timeout: Duration) -> Result<Option<ActiveMode>, String> {
        match self.call(API_CHECK_MODE, "{}", timeout, RESEND) {
            Ok(r) if r.code == 0 => ActiveMode::parse(&r.data).map(Some),
            Ok(r) => Err(format!("motion switcher CheckMode: status code {}", r.code)),
            Err(CallError::Timeout) => Ok(None),
            Err(CallError::Dds(e)) => Err(e),
        }
    }

    /// Releases the sport mode as SDK2's low-level examples do: CheckMode; while a mode is
    /// active, ReleaseMode, wait `settle`, CheckMode again, at most `attempts` times.
    pub fn release(
        &mut self,
        timeout: Duration,
        settle: Duration,
        attempts: u32,
    ) -> Result<Release, String> {
        let Some(first) = self.check_mode(timeout)? else {
            return Ok(Release::NoService);
        };
        if first.name.is_empty() {
            return Ok(Release::NothingActive);
        }
        for _ in 0..attempts {
            match self.call(API_RELEASE_MODE, "{}", timeout, RESEND) {
                Ok(r) if r.code != 0 => {
                    return Err(format!(
                        "motion switcher ReleaseMode of {:?}: status code {}",
                        first.name, r.code
                    ))
                }
                Ok(_) => {}
                Err(CallError::Timeout) => {
                    return Err(format!(
                        "motion switcher: ReleaseMode of {:?} got no answer within {:.1} s",
                        first.name,
                        timeout.as_secs_f64()
                    ))
                }
                Err(CallError::Dds(e)) => return Err(e),
            }
            std::thread::sleep(settle);
            match self.check_mode(timeout)? {
                Some(m) if m.name.is_empty() => return Ok(Release::Released(first.name)),
                Some(_) => {}
                None => {
                    return Err("motion switcher: CheckMode got no answer after ReleaseMode".into())
                }
            }
        }
        Err(format!(
            "motion switcher: mode {:?} still active after {attempts} ReleaseMode calls; \
             release it with Unitree's app or tools",
            first.name
        ))
    }
}

/// How often an unanswered request is published again.
const RESEND: Duration = Duration::from_millis(200);

impl Transport {
    /// A motion switcher client on this participant.
    pub fn motion_switcher(&self) -> Result<MotionSwitcher, String> {
        MotionSwitcher::open(&self._participant)
    }
}
