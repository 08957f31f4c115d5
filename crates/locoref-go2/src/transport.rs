//! The DDS side (rustdds, pure Rust): a participant on one network interface and domain that
//! subscribes `rt/lowstate` and publishes `rt/lowcmd` with SDK2's type names, as plain no-key
//! XCDR1 little-endian payloads encoded by [`crate::wire`]. QoS as Cyclone's defaults, which
//! the SDK's Python side uses: the writer reliable, keep-last 1; the reader best-effort,
//! keep-last `state_queue` (every LowState that arrived between two polls is used).

use crate::msg::{LowCmd, LowState, LOWCMD_TOPIC, LOWCMD_TYPE, LOWSTATE_TOPIC, LOWSTATE_TYPE};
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

/// rustdds adapter: [`Message`]'s own CDR codec.
pub struct WireAdapter<M>(PhantomData<M>);

/// The decoder of [`WireAdapter`].
pub struct WireDecoder<M>(PhantomData<M>);

impl<M> Clone for WireDecoder<M> {
    fn clone(&self) -> Self {
        Self(PhantomData)
    }
}

impl<M: Message> SerializerAdapter<M> for WireAdapter<M> {
    type Error = WireError;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &M) -> Result<bytes::Bytes, WireError> {
        let mut body = Vec::new();
        value.encode_cdr_body(&mut body);
        Ok(bytes::Bytes::from(body))
    }
}

const ENCODINGS: [RepresentationIdentifier; 1] = [RepresentationIdentifier::CDR_LE];

impl<M: Message> DeserializerAdapter<M> for WireAdapter<M> {
    type Error = WireError;
    type Decoded = M;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: M) -> M {
        decoded
    }
}

impl<'de, M: Message> Decode<'de, M> for WireDecoder<M> {
    type Error = WireError;
    fn decode_bytes(
        self,
        input: &'de [u8],
        _enc: RepresentationIdentifier,
    ) -> Result<M, WireError> {
        M::decode_cdr_body(input)
    }
}

impl<M: Message> DefaultDecoder<M> for WireAdapter<M> {
    type Decoder = WireDecoder<M>;
    const DECODER: Self::Decoder = WireDecoder(PhantomData);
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
    reader: SimpleDataReader<LowState, WireAdapter<LowState>>,
    writer: DataWriter<LowCmd, WireAdapter<LowCmd>>,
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
            .create_simple_datareader_no_key::<LowState, WireAdapter<LowState>>(
                &state_topic,
                Some(best_effort),
            )
            .map_err(|x| e("reader", &x))?;
        let publisher = participant
            .create_publisher(&reliable)
            .map_err(|x| e("publisher", &x))?;
        let writer = publisher
            .create_datawriter_no_key::<LowCmd, WireAdapter<LowCmd>>(&cmd_topic, Some(reliable))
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
