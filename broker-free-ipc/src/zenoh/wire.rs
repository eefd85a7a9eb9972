//! The bytes of one message on Zenoh: a small header that names the message type, then the
//! message's own bytes as they are in memory (the `#[repr(C)]` layout iceoryx2 puts into shared
//! memory).
//!
//! ```text
//! offset  size  field
//!      0     4  magic  "SWZ1" as a native-endian u32 (a host of the other byte order reads junk)
//!      4     4  size   size_of::<T>()
//!      8     4  align  align_of::<T>()
//!     12     4  zero
//!     16     8  name   FNV-1a 64 of the type's name (ZeroCopySend::type_name, as iceoryx2 uses)
//!     24  size  the message
//! ```
//!
//! A receiver checks all of it before it reads a `T`, the same check iceoryx2 makes when a topic
//! is opened: a message of another type (or from a build with another definition of the type) is
//! a [`WireError`], never a value read from the wrong bytes.

use iceoryx2::prelude::ZeroCopySend;

/// A type whose bytes are its whole value: what every message type is (the crate's `Message`
/// asks for more; it is not named here because the channel module names this module's error).
pub trait Plain: ZeroCopySend + zerocopy::TryFromBytes + Copy {}

impl<T: ZeroCopySend + zerocopy::TryFromBytes + Copy> Plain for T {}

/// `"SWZ1"`, written in the sender's byte order.
pub(crate) const MAGIC: u32 = u32::from_be_bytes(*b"SWZ1");

/// Length of the header in front of every message.
pub const HEADER_LEN: usize = 24;

/// What the header says about a message type: the three facts iceoryx2 compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireType {
    /// FNV-1a 64 hash of the type's name.
    pub name_hash: u64,
    /// `size_of` the type.
    pub size: u32,
    /// `align_of` the type.
    pub align: u32,
}

impl std::fmt::Display for WireType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "name hash {:#018x}, {} bytes, alignment {}",
            self.name_hash, self.size, self.align
        )
    }
}

/// Why received bytes are not a message of the expected type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The bytes are not a valid value of the type: an enum discriminant it does not have, a
    /// `bool` that is neither 0 nor 1.
    #[error(
        "the bytes are not a valid {type_name}: an enum discriminant or a bool out of range \
         (a corrupt or forged message)"
    )]
    Invalid {
        /// The receiver's type name.
        type_name: &'static str,
    },
    /// Fewer bytes than a header.
    #[error("{len} bytes, shorter than the {HEADER_LEN}-byte message header")]
    Short {
        /// Bytes received.
        len: usize,
    },
    /// The header does not start with the magic number.
    #[error(
        "the header's magic number is {found:#010x}, expected {MAGIC:#010x} (not a message of \
         this transport, or a host of the other byte order)"
    )]
    Magic {
        /// The first four bytes, read in this host's byte order.
        found: u32,
    },
    /// The header names another type than the receiver's.
    #[error(
        "the message is of another type ({found}) than {expected_name} ({expected}); every \
         process of a run must be built from the same message definitions"
    )]
    Type {
        /// The receiver's type name.
        expected_name: &'static str,
        /// The receiver's type.
        expected: WireType,
        /// What the header says.
        found: WireType,
    },
    /// The header is right but the message's length is not the type's size.
    #[error("{len} message bytes after the header, the type has {size}")]
    Length {
        /// Bytes after the header.
        len: usize,
        /// The type's size.
        size: u32,
    },
}

/// FNV-1a, 64 bit: stable across builds and hosts (std's hashers are not).
fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The type name iceoryx2 compares (`#[type_name("...")]`, or `core::any::type_name`).
pub(crate) fn type_name<T: Plain>() -> &'static str {
    // SAFETY: `type_name` is unsafe only for implementors, who promise that equal names mean
    // equal layouts; calling it reads a static string.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// The [`WireType`] of `T`.
pub fn wire_type<T: Plain>() -> WireType {
    WireType {
        name_hash: fnv1a64(type_name::<T>().as_bytes()),
        // A message type larger than 4 GiB cannot be opened on iceoryx2 either.
        size: u32::try_from(size_of::<T>()).unwrap_or(u32::MAX),
        align: u32::try_from(align_of::<T>()).unwrap_or(u32::MAX),
    }
}

/// The header and the bytes of `message`.
pub fn encode<T: Plain>(message: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + size_of::<T>());
    out.extend_from_slice(&header_for::<T>());
    // SAFETY: `T: Plain` is `Copy`, `#[repr(C)]` and holds no pointers (ZeroCopySend), so its
    // bytes are its whole value; this is the copy iceoryx2 makes into shared memory.
    let bytes =
        unsafe { std::slice::from_raw_parts((message as *const T).cast::<u8>(), size_of::<T>()) };
    out.extend_from_slice(bytes);
    out
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    u32::from_ne_bytes(b)
}

/// The header of `bytes` (checked for length and magic only).
pub fn header(bytes: &[u8]) -> Result<WireType, WireError> {
    if bytes.len() < HEADER_LEN {
        return Err(WireError::Short { len: bytes.len() });
    }
    let magic = u32_at(bytes, 0);
    if magic != MAGIC {
        return Err(WireError::Magic { found: magic });
    }
    let mut h = [0u8; 8];
    h.copy_from_slice(&bytes[16..24]);
    Ok(WireType {
        name_hash: u64::from_ne_bytes(h),
        size: u32_at(bytes, 4),
        align: u32_at(bytes, 8),
    })
}

/// The header of a `T` message (what [`encode`] puts in front of its bytes).
pub fn header_for<T: Plain>() -> [u8; HEADER_LEN] {
    let t = wire_type::<T>();
    let mut out = [0u8; HEADER_LEN];
    out[0..4].copy_from_slice(&MAGIC.to_ne_bytes());
    out[4..8].copy_from_slice(&t.size.to_ne_bytes());
    out[8..12].copy_from_slice(&t.align.to_ne_bytes());
    out[16..24].copy_from_slice(&t.name_hash.to_ne_bytes());
    out
}

/// The message in `bytes`, if its header names `T`, its length is `T`'s size and its bytes are
/// a valid `T`.
pub fn decode<T: Plain>(bytes: &[u8]) -> Result<T, WireError> {
    let found = header(bytes)?;
    let expected = wire_type::<T>();
    if found != expected {
        return Err(WireError::Type {
            expected_name: type_name::<T>(),
            expected,
            found,
        });
    }
    let body = &bytes[HEADER_LEN..];
    if body.len() != size_of::<T>() {
        return Err(WireError::Length {
            len: body.len(),
            size: expected.size,
        });
    }
    // Bytes from another host are input, not a value: every enum discriminant and `bool` is
    // checked (zerocopy's `TryFromBytes`) before they become a `T`; read unaligned (the network
    // buffer has no alignment).
    T::try_read_from_bytes(body).map_err(|_| WireError::Invalid {
        type_name: type_name::<T>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
    #[type_name("wire-test/Pair")]
    struct Pair {
        a: u32,
        b: f64,
    }

    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
    #[type_name("wire-test/Other")]
    struct Other {
        a: u32,
        b: f64,
    }

    #[test]
    fn a_message_survives_encode_and_decode() {
        let m = Pair { a: 7, b: -2.5 };
        let bytes = encode(&m);
        assert_eq!(bytes.len(), HEADER_LEN + size_of::<Pair>());
        assert_eq!(decode::<Pair>(&bytes), Ok(m));
    }

    #[test]
    fn a_type_of_the_same_layout_but_another_name_is_refused() {
        let bytes = encode(&Pair { a: 1, b: 2.0 });
        let err = decode::<Other>(&bytes).expect_err("another type name");
        assert!(matches!(
            err,
            WireError::Type {
                expected_name: "wire-test/Other",
                ..
            }
        ));
        assert!(err.to_string().contains("wire-test/Other"), "{err}");
    }

    #[test]
    fn a_type_of_another_size_is_refused() {
        let bytes = encode(&7u32);
        assert!(matches!(
            decode::<u64>(&bytes),
            Err(WireError::Type { found, expected, .. }) if found.size == 4 && expected.size == 8
        ));
    }

    #[test]
    fn short_truncated_and_foreign_bytes_are_refused() {
        let bytes = encode(&Pair { a: 1, b: 2.0 });
        assert_eq!(
            decode::<Pair>(&bytes[..10]),
            Err(WireError::Short { len: 10 })
        );
        assert!(matches!(
            decode::<Pair>(&bytes[..bytes.len() - 1]),
            Err(WireError::Length { .. })
        ));
        let mut foreign = bytes.clone();
        foreign[..4].copy_from_slice(&MAGIC.swap_bytes().to_ne_bytes());
        assert!(matches!(
            decode::<Pair>(&foreign),
            Err(WireError::Magic { .. })
        ));
    }

    #[repr(C)]
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, zerocopy::TryFromBytes)]
    #[type_name("wire-test/Mode")]
    enum Mode {
        Off = 0,
        On = 1,
    }

    #[test]
    fn an_out_of_range_discriminant_or_bool_is_invalid_not_a_value() {
        let ok = encode(&Mode::On);
        assert_eq!(decode::<Mode>(&ok), Ok(Mode::On));
        let mut bad = ok.clone();
        bad[HEADER_LEN..HEADER_LEN + 4].copy_from_slice(&9u32.to_ne_bytes());
        assert_eq!(
            decode::<Mode>(&bad),
            Err(WireError::Invalid {
                type_name: "wire-test/Mode"
            })
        );
        let mut flag = encode(&true);
        assert_eq!(decode::<bool>(&flag), Ok(true));
        flag[HEADER_LEN] = 2;
        assert!(matches!(
            decode::<bool>(&flag),
            Err(WireError::Invalid { .. })
        ));
        let _ = Mode::Off;
    }

    proptest::proptest! {
        /// Any bytes behind a valid header decode to a value or a typed error, never a panic.
        #[test]
        fn arbitrary_bytes_behind_a_valid_header_never_panic(
            body in proptest::collection::vec(proptest::num::u8::ANY, 0..12),
            small in 0u32..4,
        ) {
            let mut bytes = encode(&Mode::Off);
            bytes.truncate(HEADER_LEN);
            // Half the cases hold a small discriminant, so valid and invalid values both occur.
            let mut body = body;
            if body.len() == 4 && small < 2 {
                body.copy_from_slice(&small.to_ne_bytes());
            }
            bytes.extend_from_slice(&body);
            let as_u32 = (body.len() == 4).then(|| u32::from_ne_bytes([body[0], body[1], body[2], body[3]]));
            match decode::<Mode>(&bytes) {
                Ok(m) => proptest::prop_assert_eq!(Some(m as u32), as_u32),
                Err(WireError::Length { .. }) => proptest::prop_assert!(body.len() != 4),
                Err(WireError::Invalid { .. }) => proptest::prop_assert!(as_u32.is_some_and(|d| d > 1)),
                Err(e) => proptest::prop_assert!(false, "unexpected {}", e),
            }
        }
    }
}
