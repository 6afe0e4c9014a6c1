//! MAVLink 2 framing without I/O: a decoder that takes bytes in arbitrary chunks and hands out
//! checked frames, an encoder with sequence numbers, and message signing with the time passed in.
//!
//! The decoder resynchronises byte by byte: a start byte whose frame fails its checksum, names a
//! message outside the common dialect or carries unknown flags costs only that byte, so a valid
//! frame right after garbage is never lost.
//!
//! MAVLink 1 frames are not taken; a decoder made by [`Decoder::noting_v1`] (the ground link's)
//! counts the whole, checked ones it passes over and remembers their sender, so that the robot
//! can say why a station that speaks MAVLink 1 (pymavlink without `MAVLINK20`) is not heard.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkVersion, Message};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;

/// MAVLink 2 start byte.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 1 start byte.
pub const STX_V1: u8 = 0xFE;
/// A MAVLink 1 frame's header: start byte, length, sequence, system, component, message id.
const HEADER_LEN_V1: usize = 6;
const HEADER_LEN: usize = 10;
const CRC_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// Longest MAVLink 2 frame, signature included.
pub const MAX_FRAME_LEN: usize = HEADER_LEN + 255 + CRC_LEN + SIGNATURE_LEN;

/// One checked MAVLink 2 frame (start byte to checksum, plus the signature when signed).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    bytes: Vec<u8>,
}

impl Frame {
    /// The raw bytes, as on the wire.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }
    /// Sequence number.
    pub fn seq(&self) -> u8 {
        self.bytes[4]
    }
    /// Sender's system id.
    pub fn sys(&self) -> u8 {
        self.bytes[5]
    }
    /// Sender's component id.
    pub fn comp(&self) -> u8 {
        self.bytes[6]
    }
    /// Message id.
    pub fn msg_id(&self) -> u32 {
        u32::from_le_bytes([self.bytes[7], self.bytes[8], self.bytes[9], 0])
    }
    /// The frame carries a signature.
    pub fn signed(&self) -> bool {
        self.bytes[2] & IFLAG_SIGNED != 0
    }
    /// The payload (possibly truncated of trailing zeros, as MAVLink 2 sends it).
    pub fn payload(&self) -> &[u8] {
        &self.bytes[HEADER_LEN..HEADER_LEN + self.bytes[1] as usize]
    }
    /// Signature link id, timestamp (10 µs units since 2015-01-01) and value, when signed.
    pub fn signature(&self) -> Option<(u8, u64, &[u8])> {
        if !self.signed() {
            return None;
        }
        let s = &self.bytes[self.bytes.len() - SIGNATURE_LEN..];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&s[1..7]);
        Some((s[0], u64::from_le_bytes(ts), &s[7..]))
    }
    /// Decodes the message (common dialect).
    pub fn message(&self) -> Result<MavMessage, mavlink::error::ParserError> {
        MavMessage::parse(MavlinkVersion::V2, self.msg_id(), self.payload())
    }
}

/// What the decoder threw away, for the error counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Frames handed out.
    pub frames: u64,
    /// Bytes skipped while looking for a start byte or after a bad candidate.
    pub bytes_skipped: u64,
    /// Start bytes whose frame failed (bad checksum, unknown message, unknown flags).
    pub bad_frames: u64,
    /// Whole, checked MAVLink 1 frames passed over (by a decoder [`Decoder::noting_v1`]);
    /// their bytes are not counted as skipped.
    pub v1_frames: u64,
    /// The (system, component) of the last of them.
    pub v1_sender: Option<(u8, u8)>,
}

/// A MAVLink 2 stream decoder fed with arbitrary chunks.
#[derive(Debug, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    start: usize,
    stats: DecodeStats,
    note_v1: bool,
}

impl Decoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty decoder that also counts the MAVLink 1 frames it passes over (see
    /// [`DecodeStats::v1_frames`]). Only a frame already whole in the buffer counts: a MAVLink 1
    /// start byte never makes the decoder wait for more bytes, so the MAVLink 2 frames behind it
    /// come out as from [`Decoder::new`]'s.
    pub fn noting_v1() -> Self {
        Decoder {
            note_v1: true,
            ..Self::default()
        }
    }

    /// The length of the whole, checked MAVLink 1 frame of the common dialect at the start of
    /// `rest`, if there is one.
    fn v1_frame_len(rest: &[u8]) -> Option<usize> {
        let len = HEADER_LEN_V1 + usize::from(*rest.get(1)?) + CRC_LEN;
        let frame = rest.get(..len)?;
        let extra = extra_crc(u32::from(frame[5]))?;
        let end = len - CRC_LEN;
        let crc = mavlink::calculate_crc(&frame[1..end], extra);
        (crc.to_le_bytes() == [frame[end], frame[end + 1]]).then_some(len)
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start >= self.buf.len() / 2 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Counters so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Bytes held back waiting for the rest of a frame.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    fn skip(&mut self, n: usize) {
        self.start += n;
        self.stats.bytes_skipped += n as u64;
    }

    /// Gives up the frame begun in the pending bytes, for datagram links (UDP), where a frame
    /// never spans two datagrams: at the end of one, a frame still incomplete is cut short, and
    /// would otherwise hold back the frames after it until enough bytes came to fail its
    /// checksum. Its start byte is skipped, as for a bad frame, so that frames behind it come
    /// out of [`Decoder::next_frame`]; call it until it returns `false` (nothing pending).
    pub fn give_up_partial(&mut self) -> bool {
        if self.pending() == 0 {
            return false;
        }
        self.stats.bad_frames += 1;
        self.skip(1);
        true
    }

    /// The next complete, checked frame, or `None` until more bytes come.
    pub fn next_frame(&mut self) -> Option<Frame> {
        loop {
            let rest = &self.buf[self.start..];
            let note_v1 = self.note_v1;
            let Some(pos) = rest
                .iter()
                .position(|&b| b == STX_V2 || note_v1 && b == STX_V1)
            else {
                let n = rest.len();
                self.skip(n);
                return None;
            };
            if pos > 0 {
                self.skip(pos);
            }
            let rest = &self.buf[self.start..];
            if rest[0] == STX_V1 {
                match Self::v1_frame_len(rest) {
                    Some(len) => {
                        self.stats.v1_frames += 1;
                        self.stats.v1_sender = Some((rest[3], rest[4]));
                        self.start += len;
                    }
                    None => self.skip(1),
                }
                continue;
            }
            if rest.len() < 3 {
                return None;
            }
            let iflags = rest[2];
            if iflags & !IFLAG_SIGNED != 0 {
                self.stats.bad_frames += 1;
                self.skip(1);
                continue;
            }
            let len = HEADER_LEN
                + rest[1] as usize
                + CRC_LEN
                + if iflags & IFLAG_SIGNED != 0 {
                    SIGNATURE_LEN
                } else {
                    0
                };
            if rest.len() < HEADER_LEN {
                return None;
            }
            let msg_id = u32::from_le_bytes([rest[7], rest[8], rest[9], 0]);
            let Some(extra) = extra_crc(msg_id) else {
                self.stats.bad_frames += 1;
                self.skip(1);
                continue;
            };
            if rest.len() < len {
                return None;
            }
            let end = HEADER_LEN + rest[1] as usize;
            let crc = mavlink::calculate_crc(&rest[1..end], extra);
            if crc.to_le_bytes() != [rest[end], rest[end + 1]] {
                self.stats.bad_frames += 1;
                self.skip(1);
                continue;
            }
            let frame = Frame {
                bytes: rest[..len].to_vec(),
            };
            self.start += len;
            self.stats.frames += 1;
            return Some(frame);
        }
    }
}

/// The CRC extra byte of a common-dialect message, `None` for ids outside it.
pub fn extra_crc(msg_id: u32) -> Option<u8> {
    // PERF: the dialect has no "is known" query; a default message of the id tells, and these
    // are small plain structs.
    MavMessage::default_message_from_id(msg_id).map(|_| MavMessage::extra_crc(msg_id))
}

/// A 32-byte MAVLink 2 signing secret.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    /// The key from a key file's text: 64 hex digits, or a passphrase whose SHA-256 is the key.
    pub fn from_text(text: &str) -> Option<SigningKey> {
        let t = text.trim_end_matches(['\n', '\r']);
        if t.is_empty() {
            return None;
        }
        if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) {
            let mut k = [0u8; 32];
            for (i, k) in k.iter_mut().enumerate() {
                *k = u8::from_str_radix(&t[2 * i..2 * i + 2], 16).ok()?;
            }
            return Some(SigningKey(k));
        }
        Some(SigningKey(Sha256::digest(t.as_bytes()).into()))
    }

    fn signature(&self, signed_part: &[u8]) -> [u8; 6] {
        let mut h = Sha256::new();
        h.update(self.0);
        h.update(signed_part);
        let d = h.finalize();
        let mut s = [0u8; 6];
        s.copy_from_slice(&d[..6]);
        s
    }
}

/// Converts seconds since the Unix epoch to a signing timestamp (10 µs since 2015-01-01).
pub fn signing_timestamp(unix_s: f64) -> u64 {
    ((unix_s - 1_420_070_400.0).max(0.0) * 1e5) as u64
}

/// Why a frame was refused by the signature check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No signature while one is required.
    Unsigned,
    /// The signature does not match the key.
    BadSignature,
    /// The timestamp is not newer than the last one of its stream (a replay), or far older
    /// than the newest seen.
    Replay,
}

/// Checks signatures of received frames and remembers each stream's last timestamp.
#[derive(Debug, Clone)]
pub struct Verifier {
    key: SigningKey,
    streams: BTreeMap<(u8, u8, u8), u64>,
    newest: u64,
}

impl Verifier {
    /// A verifier for `key`; `now_ts` is the local signing time, so that old new streams are
    /// refused.
    pub fn new(key: SigningKey, now_ts: u64) -> Self {
        Verifier {
            key,
            streams: BTreeMap::new(),
            newest: now_ts,
        }
    }

    /// Accepts a correctly signed, fresh frame.
    pub fn check(&mut self, frame: &Frame) -> Result<(), Refusal> {
        let Some((link, ts, value)) = frame.signature() else {
            return Err(Refusal::Unsigned);
        };
        let b = frame.bytes();
        if self.key.signature(&b[..b.len() - 6]) != value {
            return Err(Refusal::BadSignature);
        }
        let stream = (link, frame.sys(), frame.comp());
        match self.streams.get(&stream) {
            Some(&last) if ts <= last => return Err(Refusal::Replay),
            None if ts + 60 * 100_000 < self.newest => return Err(Refusal::Replay),
            _ => {}
        }
        self.streams.insert(stream, ts);
        self.newest = self.newest.max(ts);
        Ok(())
    }
}

/// Builds frames for one sender: sequence numbers, and signatures when a key is set.
#[derive(Debug, Clone)]
pub struct Encoder {
    sys: u8,
    comp: u8,
    seq: u8,
    signer: Option<(SigningKey, u8, u64)>,
}

impl Encoder {
    /// An encoder for frames from (`sys`, `comp`).
    pub fn new(sys: u8, comp: u8) -> Self {
        Encoder {
            sys,
            comp,
            seq: 0,
            signer: None,
        }
    }

    /// Signs every frame from now on with `key` on `link_id`.
    pub fn with_signing(mut self, key: SigningKey, link_id: u8) -> Self {
        self.signer = Some((key, link_id, 0));
        self
    }

    /// Encodes `msg`; `sign_ts` is the signing time (10 µs units since 2015-01-01), made
    /// strictly increasing here. Unsigned encoders ignore it.
    pub fn encode(&mut self, msg: &MavMessage, sign_ts: u64) -> Vec<u8> {
        let mut payload = [0u8; 255];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        self.encode_raw(msg.message_id(), &payload[..n], sign_ts)
    }

    /// Encodes a payload already serialised (for messages whose fields the dialect's types
    /// cannot hold, such as a command id outside the common enum).
    pub fn encode_raw(&mut self, msg_id: u32, payload: &[u8], sign_ts: u64) -> Vec<u8> {
        let mut n = payload.len().min(255);
        // MAVLink 2 drops trailing zero bytes of the payload (at least one byte stays).
        while n > 1 && payload[n - 1] == 0 {
            n -= 1;
        }
        let signed = self.signer.is_some();
        let mut out = Vec::with_capacity(HEADER_LEN + n + CRC_LEN + SIGNATURE_LEN);
        let id = msg_id.to_le_bytes();
        out.extend_from_slice(&[
            STX_V2,
            n as u8,
            if signed { IFLAG_SIGNED } else { 0 },
            0,
            self.seq,
            self.sys,
            self.comp,
            id[0],
            id[1],
            id[2],
        ]);
        out.extend_from_slice(&payload[..n]);
        let crc = mavlink::calculate_crc(&out[1..], MavMessage::extra_crc(msg_id));
        out.extend_from_slice(&crc.to_le_bytes());
        self.seq = self.seq.wrapping_add(1);
        if let Some((key, link, last)) = &mut self.signer {
            let ts = sign_ts.max(*last + 1);
            *last = ts;
            out.push(*link);
            out.extend_from_slice(&ts.to_le_bytes()[..6]);
            let s = key.signature(&out);
            out.extend_from_slice(&s);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 15,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn wheel(l: f64) -> MavMessage {
        let mut d = [0.0; 16];
        d[0] = l;
        d[1] = -l;
        MavMessage::WHEEL_DISTANCE(WHEEL_DISTANCE_DATA {
            time_usec: 7,
            distance: d,
            count: 2,
        })
    }

    fn decode_all(chunks: &[&[u8]]) -> (Vec<MavMessage>, DecodeStats) {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        for c in chunks {
            d.push(c);
            while let Some(f) = d.next_frame() {
                out.push(f.message().expect("frames decode"));
            }
        }
        (out, d.stats())
    }

    #[test]
    fn golden_heartbeat_bytes() {
        // Checked against pymavlink: the same heartbeat from system 1, component 1, seq 0.
        let bytes = Encoder::new(1, 1).encode(&heartbeat(), 0);
        assert_eq!(
            bytes,
            [
                0xfd, 0x09, 0x00, 0x00, 0x00, 0x01, 0x01, 0x00, 0x00, 0x00, 0x0f, 0x00, 0x00, 0x00,
                0x0a, 0x00, 0x01, 0x04, 0x03, 0xb9, 0x5a
            ]
        );
    }

    #[test]
    fn every_split_point_gives_the_same_frames() {
        let mut e = Encoder::new(1, 158);
        let mut stream = Vec::new();
        stream.extend(e.encode(&heartbeat(), 0));
        stream.extend(e.encode(&wheel(1.5), 0));
        stream.extend(e.encode(&heartbeat(), 0));
        for split in 0..=stream.len() {
            let (a, b) = stream.split_at(split);
            let (msgs, stats) = decode_all(&[a, b]);
            assert_eq!(
                msgs,
                vec![heartbeat(), wheel(1.5), heartbeat()],
                "split {split}"
            );
            assert_eq!(stats.bad_frames, 0);
        }
        // Byte by byte.
        let chunks: Vec<&[u8]> = stream.chunks(1).collect();
        assert_eq!(decode_all(&chunks).0.len(), 3);
    }

    #[test]
    fn garbage_and_corruption_cost_no_following_frame() {
        let mut e = Encoder::new(1, 158);
        let good = e.encode(&wheel(2.0), 0);
        let mut corrupt = e.encode(&wheel(3.0), 0);
        corrupt[12] ^= 0x55;
        let truncated = e.encode(&heartbeat(), 0);
        let truncated = &truncated[..truncated.len() - 4];
        // A frame of another dialect: an id the common dialect does not have.
        let mut foreign = vec![0xfd, 4, 0, 0, 0, 1, 1, 0x2a, 0x2b, 0x00, 1, 2, 3, 4, 0, 0];
        foreign[1] = 4;
        let mut stream = vec![0x00, 0xfd, 0xfd, 0x13, 0xfe, 0x09];
        stream.extend(&corrupt);
        stream.extend(truncated);
        stream.extend(&foreign);
        stream.extend(&good);
        for split in 0..=stream.len() {
            let (a, b) = stream.split_at(split);
            let (msgs, stats) = decode_all(&[a, b]);
            assert_eq!(msgs, vec![wheel(2.0)], "split {split}");
            assert!(stats.bad_frames >= 4, "split {split}: {stats:?}");
        }
    }

    #[test]
    fn mavlink_1_frames_are_passed_over_and_counted_by_the_ground_links_decoder() {
        let mut v1 = Vec::new();
        let header = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        mavlink::write_v1_msg(&mut v1, header, &heartbeat()).expect("a MAVLink 1 frame");
        assert_eq!(v1[0], STX_V1);
        let mut e = Encoder::new(1, 158);
        let mut stream = v1.clone();
        stream.extend(e.encode(&wheel(1.0), 0));
        stream.extend(&v1);
        stream.extend(e.encode(&heartbeat(), 0));
        // Split anywhere: the MAVLink 2 frames come out, from either decoder.
        for split in 0..=stream.len() {
            let (a, b) = stream.split_at(split);
            for mut d in [Decoder::new(), Decoder::noting_v1()] {
                let mut out = Vec::new();
                for c in [a, b] {
                    d.push(c);
                    while let Some(f) = d.next_frame() {
                        out.push(f.message().expect("frames decode"));
                    }
                }
                assert_eq!(out, vec![wheel(1.0), heartbeat()], "split {split}");
                assert_eq!(d.stats().bad_frames, 0, "split {split}");
            }
        }
        // Whole, both are counted, with their sender; a new decoder counts none.
        let mut d = Decoder::noting_v1();
        d.push(&stream);
        while d.next_frame().is_some() {}
        let st = d.stats();
        assert_eq!((st.v1_frames, st.v1_sender), (2, Some((255, 190))));
        assert_eq!(st.bytes_skipped, 0);
        let mut d = Decoder::new();
        d.push(&stream);
        while d.next_frame().is_some() {}
        assert_eq!((d.stats().v1_frames, d.stats().v1_sender), (0, None));
        // A MAVLink 1 frame with a bad checksum is garbage, byte by byte.
        let mut bad = v1.clone();
        bad[7] ^= 1;
        let mut d = Decoder::noting_v1();
        d.push(&bad);
        assert!(d.next_frame().is_none());
        assert_eq!((d.stats().v1_frames, d.pending()), (0, 0));
    }

    #[test]
    fn a_frame_cut_short_gives_way_to_the_frames_behind_it() {
        let mut e = Encoder::new(1, 158);
        let mut cut = e.encode(&heartbeat(), 0);
        cut[1] = 255;
        let mut datagram = cut.clone();
        datagram.extend(e.encode(&wheel(1.0), 0));
        let mut d = Decoder::new();
        d.push(&datagram);
        assert!(d.next_frame().is_none(), "the cut frame waits for bytes");
        let mut out = Vec::new();
        loop {
            while let Some(f) = d.next_frame() {
                out.push(f.message().expect("frames decode"));
            }
            if !d.give_up_partial() {
                break;
            }
        }
        assert_eq!(out, vec![wheel(1.0)]);
        assert_eq!((d.pending(), d.stats().bad_frames), (0, 1));
    }

    #[test]
    fn random_bytes_then_valid_frames() {
        let mut rng = models::rng::Rng::new(42);
        let mut e = Encoder::new(1, 158);
        let mut stream = Vec::new();
        for _ in 0..20_000 {
            stream.push((rng.next_u64() & 0xff) as u8);
        }
        let n_good = 50;
        for k in 0..n_good {
            stream.extend(e.encode(&wheel(k as f64), 0));
        }
        let (msgs, stats) = decode_all(&[&stream]);
        assert_eq!(msgs.len(), n_good);
        assert!(stats.bytes_skipped >= 19_000);
    }

    #[test]
    fn signatures_verify_and_replays_are_refused() {
        let key = SigningKey::from_text("hunter2\n").expect("key");
        let mut e = Encoder::new(255, 190).with_signing(key.clone(), 0);
        let ts0 = signing_timestamp(1.8e9);
        let a = e.encode(&heartbeat(), ts0);
        let b = e.encode(&heartbeat(), ts0); // same clock: the encoder still moves on
        let mut d = Decoder::new();
        d.push(&a);
        d.push(&b);
        let fa = d.next_frame().expect("a");
        let fb = d.next_frame().expect("b");
        assert!(fa.signed());
        let mut v = Verifier::new(key.clone(), ts0);
        assert_eq!(v.check(&fa), Ok(()));
        assert_eq!(v.check(&fa), Err(Refusal::Replay));
        assert_eq!(v.check(&fb), Ok(()));
        let unsigned = Encoder::new(255, 190).encode(&heartbeat(), 0);
        d.push(&unsigned);
        assert_eq!(v.check(&d.next_frame().expect("u")), Err(Refusal::Unsigned));
        let other = SigningKey::from_text("other").expect("key");
        let mut e2 = Encoder::new(255, 190).with_signing(other, 1);
        d.push(&e2.encode(&heartbeat(), ts0 + 10));
        assert_eq!(
            v.check(&d.next_frame().expect("o")),
            Err(Refusal::BadSignature)
        );
    }

    #[test]
    fn key_files_take_hex_or_passphrase() {
        let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
        let k = SigningKey::from_text(&format!("{hex}\n")).expect("hex");
        assert_eq!(k.0[1], 0x11);
        assert_eq!(k.0[31], 0xff);
        let p = SigningKey::from_text("correct horse").expect("pass");
        assert_eq!(p.0, <[u8; 32]>::from(Sha256::digest(b"correct horse")));
        assert!(SigningKey::from_text("\n").is_none());
    }
}
