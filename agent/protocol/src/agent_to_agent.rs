//! What the two agents of the active pair tell each other.

use crate::wire::{MaybeCell, WireCell};
use broker_free_ipc::{Message, ZeroCopySend};

/// One side of the pair's gossip: the sender's quantized estimate `Q(ŷ)` (none when its
/// perception failed) and its target cell `Q(y*)`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct GossipExchange {
    /// The round number (from 1) this exchange belongs to; a receiver skips other rounds'.
    pub round: u64,
    /// Id of the sending agent, `i` or `i+1` of the active pair.
    pub sender: u32,
    /// `Q(ŷ_sender)`, or none: without both estimates neither agent moves.
    pub cell: MaybeCell,
    /// The sender's target cell `Q(y*_sender)`.
    pub target: WireCell,
}

impl Message for GossipExchange {}

/// Bytes of a feature packet one [`FeatureChunk`] carries at most.
pub const FEATURE_CHUNK_BYTES: usize = 8192;

/// Chunks one round's packet may take at most (512 KiB: 2,000 SIFT features fit).
pub const MAX_FEATURE_CHUNKS: u16 = 64;

/// What a predecessor whose successor is on another host sends instead of its frame: one
/// piece of its frame's feature packet (`vision::pipeline::wire`, keypoints and descriptors)
/// and the frame header the estimate needs (altimeter reading, camera attitude). A packet of
/// `total` chunks is cut in order (`index` 0..total); the last carries `len` ≤
/// [`FEATURE_CHUNK_BYTES`] bytes, the others are full. Messages are fixed-size, so a packet of
/// `k` chunks costs `k` × `size_of::<FeatureChunk>()` on the wire.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
pub struct FeatureChunk {
    /// The round the frame was captured in.
    pub round: u64,
    /// The frame's altimeter reading, metres.
    pub altitude_m: f64,
    /// The camera roll when the frame was captured, radians.
    pub roll_rad: f64,
    /// The camera pitch, radians.
    pub pitch_rad: f64,
    /// The capturing agent.
    pub sender: u32,
    /// Bytes of the whole packet.
    pub packet_len: u32,
    /// This chunk's place, from 0.
    pub index: u16,
    /// Chunks of the packet.
    pub total: u16,
    /// Bytes of `data` used.
    pub len: u32,
    /// The packet's bytes `index * FEATURE_CHUNK_BYTES ..`.
    pub data: [u8; FEATURE_CHUNK_BYTES],
}

impl Message for FeatureChunk {}

impl std::fmt::Debug for FeatureChunk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeatureChunk")
            .field("round", &self.round)
            .field("sender", &self.sender)
            .field("index", &self.index)
            .field("total", &self.total)
            .field("len", &self.len)
            .field("packet_len", &self.packet_len)
            .finish_non_exhaustive()
    }
}

/// The header a feature packet travels with: what the frame header says on one host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureFrameHeader {
    /// The round the frame was captured in.
    pub round: u64,
    /// The capturing agent.
    pub sender: u32,
    /// Altimeter reading, metres.
    pub altitude_m: f64,
    /// Camera roll, radians.
    pub roll_rad: f64,
    /// Camera pitch, radians.
    pub pitch_rad: f64,
}

/// A packet does not fit in [`MAX_FEATURE_CHUNKS`] chunks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "feature packet of {len} bytes: at most {} bytes ({MAX_FEATURE_CHUNKS} chunks of {FEATURE_CHUNK_BYTES}) cross hosts; lower `max_features`",
    MAX_FEATURE_CHUNKS as usize * FEATURE_CHUNK_BYTES
)]
pub struct PacketTooLarge {
    /// Bytes of the packet.
    pub len: usize,
}

impl FeatureChunk {
    /// Cuts `packet` into chunks carrying `header`.
    pub fn split(
        header: &FeatureFrameHeader,
        packet: &[u8],
    ) -> Result<Vec<FeatureChunk>, PacketTooLarge> {
        let total = packet.len().div_ceil(FEATURE_CHUNK_BYTES).max(1);
        if total > MAX_FEATURE_CHUNKS as usize {
            return Err(PacketTooLarge { len: packet.len() });
        }
        let mut out = Vec::with_capacity(total);
        for index in 0..total {
            let start = index * FEATURE_CHUNK_BYTES;
            let piece =
                &packet[start.min(packet.len())..(start + FEATURE_CHUNK_BYTES).min(packet.len())];
            let mut data = [0u8; FEATURE_CHUNK_BYTES];
            data[..piece.len()].copy_from_slice(piece);
            out.push(FeatureChunk {
                round: header.round,
                altitude_m: header.altitude_m,
                roll_rad: header.roll_rad,
                pitch_rad: header.pitch_rad,
                sender: header.sender,
                packet_len: packet.len() as u32,
                index: index as u16,
                total: total as u16,
                len: piece.len() as u32,
                data,
            });
        }
        Ok(out)
    }

    /// The header the chunk carries.
    pub fn header(&self) -> FeatureFrameHeader {
        FeatureFrameHeader {
            round: self.round,
            sender: self.sender,
            altitude_m: self.altitude_m,
            roll_rad: self.roll_rad,
            pitch_rad: self.pitch_rad,
        }
    }
}

/// A chunk that does not belong to a well-formed packet.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChunkError {
    /// Its fields contradict each other or the packet's earlier chunks.
    #[error("feature chunk {index}/{total} of round {round}: {reason}")]
    Inconsistent {
        /// The round the chunk names.
        round: u64,
        /// Its index.
        index: u16,
        /// Its total.
        total: u16,
        /// What is wrong.
        reason: String,
    },
}

/// Puts the chunks of one round's packet back together (chunks of other rounds are skipped by
/// the caller, who knows which round it waits for).
#[derive(Debug, Default)]
pub struct FeatureReassembly {
    header: Option<FeatureFrameHeader>,
    total: u16,
    packet_len: usize,
    next: u16,
    bytes: Vec<u8>,
}

impl FeatureReassembly {
    /// Adds `chunk`; returns the header and the whole packet once its last chunk is in.
    /// Chunks arrive in order (one publisher, one reliable path); a chunk out of order or
    /// contradicting the earlier ones is an error and the packet so far is dropped.
    pub fn push(
        &mut self,
        chunk: &FeatureChunk,
    ) -> Result<Option<(FeatureFrameHeader, Vec<u8>)>, ChunkError> {
        let bad = |reason: String| ChunkError::Inconsistent {
            round: chunk.round,
            index: chunk.index,
            total: chunk.total,
            reason,
        };
        let len = chunk.len as usize;
        let packet_len = chunk.packet_len as usize;
        if chunk.total == 0 || chunk.total > MAX_FEATURE_CHUNKS || chunk.index >= chunk.total {
            *self = Self::default();
            return Err(bad(format!(
                "expected 1..={MAX_FEATURE_CHUNKS} chunks and an index below the total"
            )));
        }
        if len > FEATURE_CHUNK_BYTES
            || packet_len.div_ceil(FEATURE_CHUNK_BYTES).max(1) != chunk.total as usize
        {
            *self = Self::default();
            return Err(bad(format!(
                "{len} bytes of a {packet_len}-byte packet do not make {} chunks of {FEATURE_CHUNK_BYTES}",
                chunk.total
            )));
        }
        if chunk.index == 0 {
            *self = Self {
                header: Some(chunk.header()),
                total: chunk.total,
                packet_len,
                next: 0,
                bytes: Vec::with_capacity(packet_len),
            };
        }
        let expected = self.header.is_some_and(|h| h == chunk.header())
            && self.total == chunk.total
            && self.packet_len == packet_len
            && self.next == chunk.index;
        if !expected {
            let next = self.next;
            *self = Self::default();
            return Err(bad(format!(
                "expected chunk {next} of the packet begun earlier (chunk 0 missing or a chunk lost)"
            )));
        }
        let full = chunk.index + 1 < chunk.total;
        if (full && len != FEATURE_CHUNK_BYTES) || (!full && self.bytes.len() + len != packet_len) {
            *self = Self::default();
            return Err(bad(format!("{len} bytes do not fit the packet's length")));
        }
        self.bytes.extend_from_slice(&chunk.data[..len]);
        self.next += 1;
        if self.next < self.total {
            return Ok(None);
        }
        let header = self.header.take().unwrap_or_else(|| chunk.header());
        let bytes = std::mem::take(&mut self.bytes);
        *self = Self::default();
        Ok(Some((header, bytes)))
    }
}

#[cfg(test)]
mod feature_tests {
    use super::*;

    fn header(round: u64) -> FeatureFrameHeader {
        FeatureFrameHeader {
            round,
            sender: 3,
            altitude_m: 11.5,
            roll_rad: 0.01,
            pitch_rad: -0.02,
        }
    }

    #[test]
    fn a_packet_cut_into_chunks_comes_back_whole_with_its_header() {
        for len in [0, 1, FEATURE_CHUNK_BYTES, FEATURE_CHUNK_BYTES + 1, 40_028] {
            let packet: Vec<u8> = (0..len).map(|i| (i * 31 % 251) as u8).collect();
            let chunks = FeatureChunk::split(&header(7), &packet).expect("fits");
            assert_eq!(chunks.len(), len.div_ceil(FEATURE_CHUNK_BYTES).max(1));
            let mut r = FeatureReassembly::default();
            let mut got = None;
            for (i, c) in chunks.iter().enumerate() {
                let out = r.push(c).expect("in order");
                assert_eq!(out.is_some(), i + 1 == chunks.len());
                got = got.or(out);
            }
            let (h, bytes) = got.expect("complete");
            assert_eq!(h, header(7));
            assert_eq!(bytes, packet, "{len} bytes");
        }
    }

    #[test]
    fn a_lost_chunk_is_an_error_and_the_next_packet_still_comes_through() {
        let packet = vec![5u8; 3 * FEATURE_CHUNK_BYTES - 10];
        let chunks = FeatureChunk::split(&header(1), &packet).expect("fits");
        let mut r = FeatureReassembly::default();
        assert_eq!(r.push(&chunks[0]), Ok(None));
        let e = r.push(&chunks[2]).expect_err("chunk 1 lost");
        assert!(e.to_string().contains("expected chunk 1"), "{e}");
        let next = FeatureChunk::split(&header(2), &packet).expect("fits");
        let mut done = None;
        for c in &next {
            done = r.push(c).expect("whole packet");
        }
        assert_eq!(
            done.map(|(h, b)| (h.round, b.len())),
            Some((2, packet.len()))
        );
    }

    #[test]
    fn a_packet_too_large_and_a_lying_chunk_are_refused() {
        let big = vec![0u8; MAX_FEATURE_CHUNKS as usize * FEATURE_CHUNK_BYTES + 1];
        assert!(FeatureChunk::split(&header(1), &big).is_err());
        let mut c = FeatureChunk::split(&header(1), &[1, 2, 3]).expect("fits")[0];
        c.len = FEATURE_CHUNK_BYTES as u32 + 1;
        assert!(FeatureReassembly::default().push(&c).is_err());
        c.len = 3;
        c.total = 2;
        assert!(FeatureReassembly::default().push(&c).is_err());
    }
}
