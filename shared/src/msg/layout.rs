//! Layout fingerprints of the wire types, folded into their iceoryx2 type names.
//!
//! # Problem
//! iceoryx2 lets a port onto a service when the payload's type name, size and alignment
//! match the service's (`MessageTypeDetails`). A `#[repr(C)]` struct whose fields were
//! reordered, retyped or renamed keeps its name and often its size, so a daemon of another
//! build would open the service and read the other's bytes as its own fields. Here each wire
//! type gets a 64-bit fingerprint of its layout, computed at compile time,
//!
//! `fp(S) = H(size_of S, align_of S, for each field i in declaration order: name_i, offset_of!(S, name_i), size_i, fp(T_i))`
//!
//! (H = FNV-1a 64 over the bytes of those values; a primitive's `fp` hashes its Rust name and
//! size, an array's hashes `N` and its element's `fp`), and the type name iceoryx2 compares is
//! `<base>#<fp as 16 hex digits>` (`finishing_cell::Trajectory/v3#…`). Any change of a field's
//! name, order, offset, type or of a nested type's layout changes the name, and iceoryx2 refuses
//! the service with `IncompatibleTypes`, which [`crate::ipc::open`] reports as
//! [`crate::ipc::IpcError::Incompatible`] naming the service and both type names.
//!
//! # What it owns
//! [`WireLayout`] (the trait), [`WireField`], the [`wire_struct!`](crate::wire_struct) macro
//! that defines a wire struct and its layout in one place (the listing *is* the definition, so
//! a field cannot be left out of the fingerprint), and [`check_repr_c`], which the macro runs at
//! compile time: the listed fields must tile every byte of `size_of` in declaration order
//! (wire structs carry explicit `reserved` fields instead of padding), so a struct that is not
//! `repr(C)` (reordered fields), has padding, or a hand-written listing that misses a field
//! fails.
//!
//! # Adding a field
//! Add it to the struct inside `wire_struct! { ... }` like any field: the fingerprint follows.
//! Its type must implement [`WireLayout`] (primitives, arrays of them and other `wire_struct!`
//! types do). If it would leave padding (a `u32` before a `u64`), the build fails: add or drop
//! a `reserved: u32` next to it. Bump `FORMAT_VERSION` and the `/vN` of the names as before, for humans; the
//! fingerprint refuses a mismatch even when that is forgotten.
//!
//! Must not: allocate or run anything at run time (everything is `const`).

/// One field of a wire struct as the fingerprint sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireField {
    /// Field name.
    pub name: &'static str,
    /// `offset_of!` in bytes.
    pub offset: usize,
    /// `size_of` of its type in bytes.
    pub size: usize,
    /// `align_of` of its type in bytes.
    pub align: usize,
    /// [`WireLayout::FINGERPRINT`] of its type.
    pub fingerprint: u64,
}

/// A type whose memory layout is described for the wire.
pub trait WireLayout {
    /// Fields in declaration order (empty for primitives and arrays).
    const FIELDS: &'static [WireField];
    /// Layout fingerprint (see the module docs).
    const FINGERPRINT: u64;
}

/// A message type defined with [`wire_struct!`](crate::wire_struct): what
/// [`crate::ipc::open`] accepts.
pub trait WireType: WireLayout + iceoryx2::prelude::ZeroCopySend {
    /// The type name iceoryx2 compares: `<wire_name>#<FINGERPRINT as 16 hex digits>`.
    const WIRE_NAME: &'static str;
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a 64 of `bytes`, continuing from `h`.
pub const fn fnv_bytes(mut h: u64, bytes: &[u8]) -> u64 {
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(FNV_PRIME);
        i += 1;
    }
    h
}

/// FNV-1a 64 of the little-endian bytes of `v`, continuing from `h`.
pub const fn fnv_u64(h: u64, v: u64) -> u64 {
    fnv_bytes(h, &v.to_le_bytes())
}

/// Fingerprint of a primitive: its Rust name and size.
pub const fn primitive_fingerprint(name: &str, size: usize) -> u64 {
    fnv_u64(fnv_bytes(FNV_OFFSET, name.as_bytes()), size as u64)
}

/// Fingerprint of a struct from its size, alignment and fields (declaration order).
pub const fn struct_fingerprint(size: usize, align: usize, fields: &[WireField]) -> u64 {
    let mut h = fnv_bytes(FNV_OFFSET, b"struct");
    h = fnv_u64(h, size as u64);
    h = fnv_u64(h, align as u64);
    let mut i = 0;
    while i < fields.len() {
        let f = &fields[i];
        // The name's length first, so that ("ab", "c") and ("a", "bc") differ.
        h = fnv_u64(h, f.name.len() as u64);
        h = fnv_bytes(h, f.name.as_bytes());
        h = fnv_u64(h, f.offset as u64);
        h = fnv_u64(h, f.size as u64);
        h = fnv_u64(h, f.fingerprint);
        i += 1;
    }
    h
}

/// Why a field listing does not describe a padding-free `#[repr(C)]` struct.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayoutError {
    /// Field `field` is at `offset` where the listed fields before it end at `expected`: a
    /// field before it is missing from the listing, the struct is not `repr(C)`, or the
    /// compiler put padding there (add an explicit `reserved` field).
    Offset {
        /// Field name.
        field: &'static str,
        /// Its actual offset.
        offset: usize,
        /// Where the listed fields before it end.
        expected: usize,
    },
    /// The struct is `size` bytes, the listed fields end at `expected`: a last field is
    /// missing, or there is trailing padding.
    Size {
        /// `size_of` the struct.
        size: usize,
        /// End of the listed fields.
        expected: usize,
    },
}

impl core::fmt::Display for LayoutError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Offset { field, offset, expected } => write!(
                f,
                "field '{field}' is at byte {offset}, the listed fields before it end at {expected}: a field is missing from the listing, the struct is not #[repr(C)], or it needs an explicit reserved field instead of padding"
            ),
            Self::Size { size, expected } => write!(
                f,
                "the struct is {size} bytes, the listed fields end at {expected}: a field is missing from the listing, or it needs an explicit reserved field instead of trailing padding"
            ),
        }
    }
}

/// Checks that `fields`, in order, tile the struct: each starts where the previous one ends
/// and the last ends at `size`. Wire structs have no implicit padding (gaps are explicit
/// `reserved` fields, so no uninitialised byte goes to shared memory), which makes the check
/// exact: a field left out of a listing always leaves a gap, even one alignment could have
/// explained. With no gaps, declaration order equals `#[repr(C)]` order, so a struct the
/// compiler reordered also fails.
pub const fn check_repr_c(size: usize, fields: &[WireField]) -> Result<(), LayoutError> {
    let mut end = 0;
    let mut i = 0;
    while i < fields.len() {
        let f = &fields[i];
        if f.offset != end {
            return Err(LayoutError::Offset { field: f.name, offset: f.offset, expected: end });
        }
        end = f.offset + f.size;
        i += 1;
    }
    if end != size {
        return Err(LayoutError::Size { size, expected: end });
    }
    Ok(())
}

/// Length of `<base>#<16 hex digits>`.
pub const fn name_len(base: &str) -> usize {
    base.len() + 17
}

/// The bytes of `<base>#<fp as 16 lowercase hex digits>`; `N` must be [`name_len`]`(base)`.
pub const fn name_bytes<const N: usize>(base: &str, fp: u64) -> [u8; N] {
    assert!(N == base.len() + 17, "name_bytes: N must be name_len(base)");
    let mut out = [0u8; N];
    let b = base.as_bytes();
    let mut i = 0;
    while i < b.len() {
        out[i] = b[i];
        i += 1;
    }
    out[b.len()] = b'#';
    let mut d = 0;
    while d < 16 {
        let nibble = ((fp >> (60 - 4 * d)) & 0xf) as u8;
        out[b.len() + 1 + d] = if nibble < 10 { b'0' + nibble } else { b'a' + nibble - 10 };
        d += 1;
    }
    out
}

/// Compile-time check that a field type can travel (used by [`wire_struct!`](crate::wire_struct)).
pub const fn assert_zero_copy_send<T: iceoryx2::prelude::ZeroCopySend + WireLayout>() {}

macro_rules! primitive {
    ($($t:ty),*) => {$(
        impl WireLayout for $t {
            const FIELDS: &'static [WireField] = &[];
            const FINGERPRINT: u64 = primitive_fingerprint(stringify!($t), core::mem::size_of::<$t>());
        }
    )*};
}
primitive!(u8, u16, u32, u64, i8, i16, i32, i64, f32, f64, bool);

impl<T: WireLayout, const N: usize> WireLayout for [T; N] {
    const FIELDS: &'static [WireField] = &[];
    const FINGERPRINT: u64 = fnv_u64(fnv_u64(fnv_bytes(FNV_OFFSET, b"array"), N as u64), T::FINGERPRINT);
}

/// Defines a `#[repr(C)]` wire struct, its [`WireLayout`] and its `ZeroCopySend` with the
/// type name `<wire_name>#<fingerprint>`. Write the struct as usual, with `ZeroCopySend`
/// left out of the derives and `#[wire_name = "..."]` first:
///
/// ```
/// shared::wire_struct! {
/// #[wire_name = "example::Pair/v1"]
/// /// Two numbers.
/// #[derive(Debug, Clone, Copy)]
/// #[repr(C)]
/// pub struct Pair {
///     /// First.
///     pub a: u32,
///     /// Explicit padding, zero.
///     pub reserved: u32,
///     /// Second.
///     pub b: f64,
/// }
/// }
/// use iceoryx2::prelude::ZeroCopySend;
/// let name = unsafe { <Pair as ZeroCopySend>::type_name() };
/// assert!(name.starts_with("example::Pair/v1#") && name.len() == "example::Pair/v1#".len() + 16);
/// ```
///
/// At compile time it checks that every field's type is `ZeroCopySend + WireLayout` and that
/// the fields tile the struct without padding ([`check_repr_c`]).
#[macro_export]
macro_rules! wire_struct {
    (
        #[wire_name = $base:literal]
        $(#[$m:meta])*
        $vis:vis struct $name:ident {
            $( $(#[$fm:meta])* $fvis:vis $f:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[$m])*
        $vis struct $name {
            $( $(#[$fm])* $fvis $f : $t ),*
        }

        impl $crate::msg::layout::WireLayout for $name {
            const FIELDS: &'static [$crate::msg::layout::WireField] = &[$(
                $crate::msg::layout::WireField {
                    name: stringify!($f),
                    offset: core::mem::offset_of!($name, $f),
                    size: core::mem::size_of::<$t>(),
                    align: core::mem::align_of::<$t>(),
                    fingerprint: <$t as $crate::msg::layout::WireLayout>::FINGERPRINT,
                }
            ),*];
            const FINGERPRINT: u64 = $crate::msg::layout::struct_fingerprint(
                core::mem::size_of::<$name>(),
                core::mem::align_of::<$name>(),
                <$name as $crate::msg::layout::WireLayout>::FIELDS,
            );
        }

        const _: () = {
            $( $crate::msg::layout::assert_zero_copy_send::<$t>(); )*
            if let Err(_) = $crate::msg::layout::check_repr_c(
                core::mem::size_of::<$name>(),
                <$name as $crate::msg::layout::WireLayout>::FIELDS,
            ) {
                panic!(concat!(
                    "wire_struct!: ",
                    stringify!($name),
                    " has padding or is not #[repr(C)]: add explicit reserved fields (see msg::layout::check_repr_c)"
                ));
            }
            const LEN: usize = $crate::msg::layout::name_len($base);
            const BYTES: [u8; LEN] = $crate::msg::layout::name_bytes::<LEN>(
                $base,
                <$name as $crate::msg::layout::WireLayout>::FINGERPRINT,
            );
            const NAME: &str = match core::str::from_utf8(&BYTES) {
                Ok(s) => s,
                Err(_) => panic!("wire_struct!: the type name is not UTF-8"),
            };
            impl $crate::msg::layout::WireType for $name {
                const WIRE_NAME: &'static str = NAME;
            }
            // SAFETY: every field is ZeroCopySend (checked above), the struct is laid out as
            // #[repr(C)] (checked above), and the name carries the layout's fingerprint, so a
            // peer with the same name has the same layout.
            #[allow(unsafe_code)]
            unsafe impl iceoryx2::prelude::ZeroCopySend for $name {
                unsafe fn type_name() -> &'static str {
                    NAME
                }
            }
        };
    };
}

#[cfg(test)]
mod tests {
    use iceoryx2::prelude::ZeroCopySend;

    use super::*;
    use crate::msg::{ExecutorEvent, Feedback, Header, Heartbeat, ProcessParams, RobotState, Trajectory};

    fn type_name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: only reads the name.
        #[allow(unsafe_code)]
        unsafe {
            <T as ZeroCopySend>::type_name()
        }
    }

    /// Brute-force byte map of a listing: which bytes of the struct its fields cover (and that
    /// no two overlap), independent of `check_repr_c`'s arithmetic.
    fn covered(fields: &[WireField], size: usize) -> Vec<bool> {
        let mut c = vec![false; size];
        for f in fields {
            for b in &mut c[f.offset..f.offset + f.size] {
                assert!(!*b, "field '{}' overlaps another", f.name);
                *b = true;
            }
        }
        c
    }

    /// (Rust name, size, alignment, fields, fingerprint, wire name) of one type.
    type Row = (&'static str, usize, usize, &'static [WireField], u64, &'static str);

    fn every_wire_type() -> Vec<Row> {
        fn row<T: WireLayout + ZeroCopySend>() -> Row {
            (core::any::type_name::<T>(), size_of::<T>(), align_of::<T>(), T::FIELDS, T::FINGERPRINT, type_name::<T>())
        }
        vec![
            row::<Header>(),
            row::<Heartbeat>(),
            row::<ExecutorEvent>(),
            row::<Feedback>(),
            row::<ProcessParams>(),
            row::<RobotState>(),
            row::<Trajectory>(),
        ]
    }

    #[test]
    fn every_wire_type_lists_every_byte_and_names_its_fingerprint() {
        for (rust, size, align, fields, fp, name) in every_wire_type() {
            assert!(!fields.is_empty(), "{rust}");
            assert_eq!(check_repr_c(size, fields), Ok(()), "{rust}");
            // Every byte belongs to exactly one listed field (no padding), by a byte map.
            let c = covered(fields, size);
            assert!(c.iter().all(|b| *b), "{rust}: uncovered byte at {:?}", c.iter().position(|b| !*b));
            let sum: usize = fields.iter().map(|f| f.size).sum();
            assert_eq!(sum, size, "{rust}");
            assert_eq!(size % align, 0, "{rust}");
            assert!(name.ends_with(&format!("#{fp:016x}")), "{rust}: {name}");
            assert!(name.starts_with("finishing_cell::"), "{rust}: {name}");
        }
        // The nested types' fingerprints are what the outer listing carries.
        let t = Trajectory::FIELDS;
        assert_eq!(t.iter().find(|f| f.name == "header").unwrap().fingerprint, Header::FINGERPRINT);
        assert_eq!(t.iter().find(|f| f.name == "params").unwrap().fingerprint, ProcessParams::FINGERPRINT);
        // Names are distinct per type.
        let mut names: Vec<_> = every_wire_type().iter().map(|r| r.5).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), 7);
    }

    #[test]
    fn a_listing_that_misses_a_field_is_caught() {
        // Planted faults on Trajectory's real listing: drop a middle field, the last field,
        // and swap two fields' order.
        let all = Trajectory::FIELDS;
        let i = all.iter().position(|f| f.name == "blend_fraction").unwrap();
        let mut missing_middle = all.to_vec();
        missing_middle.remove(i);
        let e = check_repr_c(size_of::<Trajectory>(), &missing_middle).unwrap_err();
        assert!(matches!(e, LayoutError::Offset { field: "duration_s", .. }), "{e:?}");
        assert!(e.to_string().contains("'duration_s'"), "{e}");

        let mut missing_last = all.to_vec();
        missing_last.pop();
        let e = check_repr_c(size_of::<Trajectory>(), &missing_last).unwrap_err();
        assert!(matches!(e, LayoutError::Size { .. }), "{e:?}");

        let mut swapped = all.to_vec();
        swapped.swap(1, 2);
        assert!(check_repr_c(size_of::<Trajectory>(), &swapped).is_err());

        // A u32 dropped before a u64 leaves a gap alignment alone would explain: still caught.
        let h = Header::FIELDS;
        let no_reserved: Vec<_> = h.iter().copied().filter(|f| f.name != "reserved").collect();
        assert!(check_repr_c(size_of::<Header>(), &no_reserved).is_err());
    }

    crate::wire_struct! {
    #[wire_name = "test::Probe/v1"]
    #[derive(Debug, Clone, Copy, Default)]
    #[repr(C)]
    struct ProbeAb {
        a: u32,
        b: u32,
        c: u64,
    }
    }

    mod swapped {
        crate::wire_struct! {
        #[wire_name = "test::Probe/v1"]
        #[derive(Debug, Clone, Copy, Default)]
        #[repr(C)]
        pub struct ProbeAb {
            pub b: u32,
            pub a: u32,
            pub c: u64,
        }
        }
        crate::wire_struct! {
        #[wire_name = "test::Probe/v1"]
        #[derive(Debug, Clone, Copy, Default)]
        #[repr(C)]
        pub struct ProbeRetyped {
            pub a: u32,
            pub b: f32,
            pub c: u64,
        }
        }
        crate::wire_struct! {
        #[wire_name = "test::Probe/v1"]
        #[derive(Debug, Clone, Copy, Default)]
        #[repr(C)]
        pub struct ProbeRenamed {
            pub a: u32,
            pub bb: u32,
            pub c: u64,
        }
        }
        crate::wire_struct! {
        #[wire_name = "test::Probe/v1"]
        #[derive(Debug, Clone, Copy, Default)]
        #[repr(C)]
        pub struct ProbeSame {
            pub a: u32,
            pub b: u32,
            pub c: u64,
        }
        }
    }

    #[test]
    fn field_order_type_and_name_change_the_fingerprint() {
        assert_eq!(size_of::<ProbeAb>(), size_of::<swapped::ProbeAb>());
        let fp = ProbeAb::FINGERPRINT;
        assert_ne!(fp, swapped::ProbeAb::FINGERPRINT);
        assert_ne!(fp, swapped::ProbeRetyped::FINGERPRINT);
        assert_ne!(fp, swapped::ProbeRenamed::FINGERPRINT);
        // Same fields, another Rust name: same layout, same fingerprint and wire name.
        assert_eq!(fp, swapped::ProbeSame::FINGERPRINT);
        assert_eq!(type_name::<ProbeAb>(), type_name::<swapped::ProbeSame>());
        assert_ne!(type_name::<ProbeAb>(), type_name::<swapped::ProbeAb>());
        // A nested change reaches the outer fingerprint: [ProbeAb; 2] vs [swapped; 2].
        assert_ne!(<[ProbeAb; 2]>::FINGERPRINT, <[swapped::ProbeAb; 2]>::FINGERPRINT);
        assert_ne!(<[u32; 2]>::FINGERPRINT, <[u32; 3]>::FINGERPRINT);
        // The hash against an independent FNV-1a reference value ("a" → 0xaf63dc4c8601ec8c).
        assert_eq!(fnv_bytes(FNV_OFFSET, b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(name_bytes::<{ name_len("x") }>("x", 0x0123_4567_89ab_cdef), *b"x#0123456789abcdef");
    }
}
