//! The OpenIGTLink wire format, decoded without IO: the 58-byte header, the
//! version-2 extended header with its metadata (skipped by size), and IMAGE
//! bodies, turned into 8-bit grayscale pixels with their geometry. Also a
//! streaming decoder that cuts a byte stream into messages, and the counters
//! of what was decoded and why anything was rejected.
//!
//! Every length in a message is untrusted: it is checked against the bytes
//! present and against fixed bounds (`MAX_BODY_SIZE`, `MAX_IMAGE_PIXELS`)
//! before anything is allocated, and every failure is a `Reject` with a
//! counted `RejectReason`, never a panic. Sockets, clocks and `Mat`s are the
//! client's business (`client.rs`), not this module's.

use std::fmt;

/// Size of the OpenIGTLink header that starts every message.
pub const HEADER_SIZE: usize = 58;
/// Size of the version-2 extended header (the smallest one allowed).
pub const EXT_HEADER_SIZE: usize = 12;
/// Size of the IMAGE header that starts an IMAGE message's content.
pub const IMAGE_HEADER_SIZE: usize = 72;
/// The largest message body accepted: 64 MiB, far above a 4096 x 4096
/// 16-bit frame (32 MiB). Larger announced sizes are rejected before any
/// byte of the body is buffered.
pub const MAX_BODY_SIZE: u64 = 64 << 20;
/// The largest full image (width x height) accepted, 4096 x 4096: bounds the
/// canvas a small subvolume would otherwise make us allocate.
pub const MAX_IMAGE_PIXELS: u64 = 4096 * 4096;
/// The largest body a stream skips whole when it is over [`MAX_BODY_SIZE`]
/// (a valid header of a known type): 1 GiB. Its bytes are CRC-checked as
/// they are discarded, never buffered; a larger announced size (or a CRC
/// that does not match) loses the framing.
pub const MAX_SKIP_SIZE: u64 = 1 << 30;

/// CRC-64 as OpenIGTLink computes it (`igtl_util.c`): ECMA-182 polynomial,
/// most significant bit first, initial value 0, no final XOR.
pub const CRC64_POLY: u64 = 0x42F0_E1EB_A9EA_3693;

const CRC64_TABLE: [u64; 256] = crc64_table();

const fn crc64_table() -> [u64; 256] {
    let mut table = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u64) << 56;
        let mut bit = 0;
        while bit < 8 {
            c = if c & (1 << 63) != 0 {
                (c << 1) ^ CRC64_POLY
            } else {
                c << 1
            };
            bit += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// CRC-64 of `data` as carried in the header's CRC field.
pub fn crc64(data: &[u8]) -> u64 {
    data.iter().fold(0u64, |crc, &b| {
        CRC64_TABLE[(((crc >> 56) as u8) ^ b) as usize] ^ (crc << 8)
    })
}

/// Why a message (or the stream) was rejected. Each has a counter in
/// `DecodeStats`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// The bytes end before the message does (a cut buffer, or a sender
    /// that closed the connection mid-message).
    Truncated,
    /// The header's version is neither 1 nor 2.
    BadVersion,
    /// The type name is not printable ASCII: the header is garbage.
    BadTypeName,
    /// The body size (or an image's size) is over the documented bound.
    TooLarge,
    /// The body's CRC-64 differs from the header's.
    CrcMismatch,
    /// A version-2 extended header whose sizes do not fit the body.
    BadExtendedHeader,
    /// IMAGE header fields that contradict each other (subvolume outside the
    /// image, zero sizes, unknown image header version).
    BadImageHeader,
    /// IMAGE pixel data shorter or longer than the image header says.
    ImageSizeMismatch,
    /// A valid IMAGE this decoder does not handle (volumes, vector pixels,
    /// 32-bit and float scalars).
    UnsupportedImage,
    /// A type name that is not in the OpenIGTLink specification.
    UnknownType,
    /// The sender sent nothing for longer than the stall timeout.
    Stalled,
    /// A single message took longer than the message timeout to arrive.
    Slow,
}

impl RejectReason {
    pub const ALL: [RejectReason; 12] = [
        RejectReason::Truncated,
        RejectReason::BadVersion,
        RejectReason::BadTypeName,
        RejectReason::TooLarge,
        RejectReason::CrcMismatch,
        RejectReason::BadExtendedHeader,
        RejectReason::BadImageHeader,
        RejectReason::ImageSizeMismatch,
        RejectReason::UnsupportedImage,
        RejectReason::UnknownType,
        RejectReason::Stalled,
        RejectReason::Slow,
    ];

    /// A short name for logs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::Truncated => "truncated",
            RejectReason::BadVersion => "bad version",
            RejectReason::BadTypeName => "bad type name",
            RejectReason::TooLarge => "too large",
            RejectReason::CrcMismatch => "crc mismatch",
            RejectReason::BadExtendedHeader => "bad extended header",
            RejectReason::BadImageHeader => "bad image header",
            RejectReason::ImageSizeMismatch => "image size mismatch",
            RejectReason::UnsupportedImage => "unsupported image",
            RejectReason::UnknownType => "unknown type",
            RejectReason::Stalled => "stalled",
            RejectReason::Slow => "slow",
        }
    }

    fn index(self) -> usize {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }

    /// Whether the stream has lost its framing after this reject: the next
    /// message boundary cannot be trusted, so the connection is unusable.
    pub fn is_fatal(self) -> bool {
        matches!(
            self,
            RejectReason::BadVersion | RejectReason::BadTypeName | RejectReason::TooLarge
        )
    }
}

/// A rejected message: the reason (counted) and what exactly was wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reject {
    pub reason: RejectReason,
    /// The message's type name, when the header got that far.
    pub type_name: Option<String>,
    pub detail: String,
}

impl Reject {
    fn new(reason: RejectReason, detail: impl Into<String>) -> Self {
        Reject {
            reason,
            type_name: None,
            detail: detail.into(),
        }
    }
    fn of(mut self, type_name: &str) -> Self {
        self.type_name = Some(type_name.to_string());
        self
    }
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.type_name {
            Some(t) => write!(
                f,
                "{} message rejected ({}): {}",
                t,
                self.reason.name(),
                self.detail
            ),
            None => write!(
                f,
                "message rejected ({}): {}",
                self.reason.name(),
                self.detail
            ),
        }
    }
}

/// The 58-byte OpenIGTLink header, all fields big-endian.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// 1: no extended header; 2: extended header and metadata (protocol 3).
    pub version: u16,
    pub type_name: String,
    pub device_name: String,
    /// 32.32 fixed point: seconds in the high word, fraction in the low.
    pub timestamp: u64,
    pub body_size: u64,
    pub crc: u64,
}

impl Header {
    /// Parses and checks a header: version, type name and body-size bound.
    pub fn parse(b: &[u8]) -> Result<Header, Reject> {
        let h = Header::parse_unbounded(b)?;
        if h.body_size > MAX_BODY_SIZE {
            return Err(Reject::new(
                RejectReason::TooLarge,
                format!(
                    "body size {} bytes is over the {MAX_BODY_SIZE}-byte limit",
                    h.body_size
                ),
            )
            .of(&h.type_name));
        }
        Ok(h)
    }

    /// [`Header::parse`] without the body-size bound.
    fn parse_unbounded(b: &[u8]) -> Result<Header, Reject> {
        if b.len() < HEADER_SIZE {
            return Err(Reject::new(
                RejectReason::Truncated,
                format!("header is {HEADER_SIZE} bytes, only {} present", b.len()),
            ));
        }
        let type_raw = &b[2..14];
        let type_name = ascii_field(type_raw).ok_or_else(|| {
            Reject::new(
                RejectReason::BadTypeName,
                format!("type name bytes {type_raw:02x?} are not printable ASCII"),
            )
        })?;
        if type_name.is_empty() {
            return Err(Reject::new(RejectReason::BadTypeName, "empty type name"));
        }
        let version = be16(b, 0);
        if !(1..=2).contains(&version) {
            return Err(Reject::new(
                RejectReason::BadVersion,
                format!("header version {version}; expected 1 or 2"),
            )
            .of(&type_name));
        }
        let device = &b[14..34];
        let end = device.iter().position(|&c| c == 0).unwrap_or(device.len());
        let device_name = String::from_utf8_lossy(&device[..end]).into_owned();
        let body_size = be64(b, 42);
        Ok(Header {
            version,
            type_name,
            device_name,
            timestamp: be64(b, 34),
            body_size,
            crc: be64(b, 50),
        })
    }

    /// The timestamp in seconds (0 when the sender left it unset).
    pub fn timestamp_s(&self) -> f64 {
        (self.timestamp >> 32) as f64 + (self.timestamp & 0xFFFF_FFFF) as f64 / 4_294_967_296.0
    }

    /// Serializes the header (for test peers, seed corpora and encoders).
    pub fn encode(&self) -> [u8; HEADER_SIZE] {
        let mut h = [0u8; HEADER_SIZE];
        h[0..2].copy_from_slice(&self.version.to_be_bytes());
        let t = self.type_name.as_bytes();
        h[2..2 + t.len().min(12)].copy_from_slice(&t[..t.len().min(12)]);
        let d = self.device_name.as_bytes();
        h[14..14 + d.len().min(20)].copy_from_slice(&d[..d.len().min(20)]);
        h[34..42].copy_from_slice(&self.timestamp.to_be_bytes());
        h[42..50].copy_from_slice(&self.body_size.to_be_bytes());
        h[50..58].copy_from_slice(&self.crc.to_be_bytes());
        h
    }
}

/// A NUL-padded ASCII field, if it is printable.
fn ascii_field(raw: &[u8]) -> Option<String> {
    let end = raw.iter().position(|&c| c == 0).unwrap_or(raw.len());
    let s = &raw[..end];
    s.iter()
        .all(|c| c.is_ascii_graphic())
        .then(|| String::from_utf8_lossy(s).into_owned())
}

fn be16(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}
fn be32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}
fn be64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_be_bytes(a)
}
fn bef32(b: &[u8], at: usize) -> f32 {
    f32::from_bits(be32(b, at))
}

/// Message types of the OpenIGTLink specification (versions 1 to 3). Query
/// and control variants are these with a `GET_`, `STT_`, `STP_` or `RTS_`
/// prefix.
const KNOWN_TYPES: &[&str] = &[
    "IMAGE",
    "TRANSFORM",
    "POSITION",
    "STATUS",
    "CAPABILITY",
    "IMGMETA",
    "LBMETA",
    "COLORT",
    "POINT",
    "TRAJ",
    "TDATA",
    "QTDATA",
    "SENSOR",
    "STRING",
    "NDARRAY",
    "BIND",
    "QTRANS",
    "POLYDATA",
    "LABEL",
    "COMMAND",
    "VIDEO",
    "VIDEOMETA",
];

/// Whether `name` is a message type of the specification.
pub fn is_known_type(name: &str) -> bool {
    let base = ["GET_", "STT_", "STP_", "RTS_"]
        .iter()
        .find_map(|p| name.strip_prefix(p))
        .unwrap_or(name);
    KNOWN_TYPES.contains(&base)
}

/// Pixel types this decoder turns into 8-bit gray.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarType {
    Int8,
    Uint8,
    Int16,
    Uint16,
}

impl ScalarType {
    /// The IMAGE header's scalar type code: 2 int8, 3 uint8, 4 int16,
    /// 5 uint16 (6 int32, 7 uint32, 10 float32, 11 float64 are not taken).
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            2 => Some(ScalarType::Int8),
            3 => Some(ScalarType::Uint8),
            4 => Some(ScalarType::Int16),
            5 => Some(ScalarType::Uint16),
            _ => None,
        }
    }
    pub fn code(self) -> u8 {
        match self {
            ScalarType::Int8 => 2,
            ScalarType::Uint8 => 3,
            ScalarType::Int16 => 4,
            ScalarType::Uint16 => 5,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::Int8 => "int8",
            ScalarType::Uint8 => "uint8",
            ScalarType::Int16 => "int16",
            ScalarType::Uint16 => "uint16",
        }
    }
    pub fn bytes(self) -> usize {
        match self {
            ScalarType::Int8 | ScalarType::Uint8 => 1,
            ScalarType::Int16 | ScalarType::Uint16 => 2,
        }
    }
}

/// A decoded IMAGE message: the full image's size, the subvolume the
/// message carries, and that subvolume's pixels as 8-bit gray.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Full image size in pixels (RI, RJ); RK is always 1 here.
    pub width: u16,
    pub height: u16,
    /// The subvolume carried: offset and size in pixels.
    pub sub_x: u16,
    pub sub_y: u16,
    pub sub_w: u16,
    pub sub_h: u16,
    pub scalar: ScalarType,
    /// 1 RAS, 2 LPS (kept as sent).
    pub coordinate: u8,
    /// mm per pixel along i (columns) and j (rows): the norms of the
    /// matrix's first two columns. `None` if they are not finite and > 0.
    pub spacing_mm: Option<(f64, f64)>,
    /// `sub_w * sub_h` gray pixels, row-major. 8-bit scalars as sent (int8
    /// shifted by +128); 16-bit ones scaled by `scale_to_u8`.
    pub pixels: Vec<u8>,
}

impl Image {
    /// Whether the message carries the whole image.
    pub fn is_full(&self) -> bool {
        self.sub_x == 0 && self.sub_y == 0 && self.sub_w == self.width && self.sub_h == self.height
    }

    /// Writes the subvolume into a full-size canvas (`width * height`
    /// bytes). The caller keeps the canvas between messages, so a partial
    /// update leaves the rest of the previous image in place.
    pub fn paint(&self, canvas: &mut [u8]) {
        let w = self.width as usize;
        let sw = self.sub_w as usize;
        for (r, row) in self.pixels.chunks_exact(sw.max(1)).enumerate() {
            let at = (self.sub_y as usize + r) * w + self.sub_x as usize;
            if let Some(dst) = canvas.get_mut(at..at + sw) {
                dst.copy_from_slice(row);
            }
        }
    }
}

/// What a message held.
#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    Image(Image),
    /// A valid message of another type of the specification: skipped.
    Skipped,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub header: Header,
    /// From the version-2 extended header.
    pub message_id: Option<u32>,
    pub body: Body,
}

/// Decodes one whole message from the start of `buf`, returning it and the
/// bytes it took. `buf` may hold more after it.
pub fn decode_message(buf: &[u8]) -> Result<(Message, usize), Reject> {
    let header = Header::parse(buf)?;
    let total = HEADER_SIZE as u64 + header.body_size;
    if (buf.len() as u64) < total {
        return Err(Reject::new(
            RejectReason::Truncated,
            format!(
                "body is {} bytes, only {} present",
                header.body_size,
                buf.len() - HEADER_SIZE
            ),
        )
        .of(&header.type_name));
    }
    let total = total as usize; // <= MAX_BODY_SIZE + 58, and within buf
    let body = &buf[HEADER_SIZE..total];
    decode_body(header, body).map(|m| (m, total))
}

/// Decodes a message body whose header is already parsed; `body` must be
/// exactly `header.body_size` bytes.
pub fn decode_body(header: Header, body: &[u8]) -> Result<Message, Reject> {
    let name = header.type_name.clone();
    if body.len() as u64 != header.body_size {
        return Err(Reject::new(
            RejectReason::Truncated,
            format!("body is {} bytes, {} present", header.body_size, body.len()),
        )
        .of(&name));
    }
    let crc = crc64(body);
    if crc != header.crc {
        return Err(Reject::new(
            RejectReason::CrcMismatch,
            format!(
                "CRC-64 of the {}-byte body is {crc:#018x}, header says {:#018x}",
                body.len(),
                header.crc
            ),
        )
        .of(&name));
    }
    let (content, message_id) = if header.version >= 2 {
        let (c, id) = strip_extended_header(body).map_err(|r| r.of(&name))?;
        (c, Some(id))
    } else {
        (body, None)
    };
    let body = if name == "IMAGE" {
        Body::Image(decode_image(content).map_err(|r| r.of(&name))?)
    } else if is_known_type(&name) {
        Body::Skipped
    } else {
        return Err(Reject::new(
            RejectReason::UnknownType,
            format!("type {name:?} is not in the OpenIGTLink specification"),
        )
        .of(&name));
    };
    Ok(Message {
        header,
        message_id,
        body,
    })
}

/// Splits a version-2 body into its content; the metadata header and
/// metadata that follow it are skipped by their declared sizes.
fn strip_extended_header(body: &[u8]) -> Result<(&[u8], u32), Reject> {
    let bad = |d: String| Reject::new(RejectReason::BadExtendedHeader, d);
    if body.len() < EXT_HEADER_SIZE {
        return Err(bad(format!(
            "body of {} bytes is shorter than the {EXT_HEADER_SIZE}-byte extended header",
            body.len()
        )));
    }
    let ext = be16(body, 0) as usize;
    let meta_header = be16(body, 2) as usize;
    let meta = be32(body, 4) as usize;
    let id = be32(body, 8);
    if ext < EXT_HEADER_SIZE || ext > body.len() {
        return Err(bad(format!(
            "extended header size {ext} outside {EXT_HEADER_SIZE}..={}",
            body.len()
        )));
    }
    let rest = body.len() - ext;
    match meta_header.checked_add(meta) {
        Some(m) if m <= rest => Ok((&body[ext..body.len() - m], id)),
        _ => Err(bad(format!(
            "metadata header ({meta_header} bytes) and metadata ({meta} bytes) exceed the \
             {rest} bytes after the extended header"
        ))),
    }
}

/// Decodes IMAGE content: the 72-byte image header and the pixel data.
pub fn decode_image(c: &[u8]) -> Result<Image, Reject> {
    if c.len() < IMAGE_HEADER_SIZE {
        return Err(Reject::new(
            RejectReason::BadImageHeader,
            format!(
                "content of {} bytes is shorter than the {IMAGE_HEADER_SIZE}-byte image header",
                c.len()
            ),
        ));
    }
    let bad = |d: String| Reject::new(RejectReason::BadImageHeader, d);
    let unsupported = |d: String| Reject::new(RejectReason::UnsupportedImage, d);
    let version = be16(c, 0);
    if !(1..=2).contains(&version) {
        return Err(bad(format!("image header version {version}; expected 1")));
    }
    let components = c[2];
    let scalar_code = c[3];
    let endian = c[4];
    let coordinate = c[5];
    let size = [be16(c, 6), be16(c, 8), be16(c, 10)];
    let m: Vec<f64> = (0..12).map(|k| bef32(c, 12 + 4 * k) as f64).collect();
    let off = [be16(c, 60), be16(c, 62), be16(c, 64)];
    let sub = [be16(c, 66), be16(c, 68), be16(c, 70)];
    if components != 1 {
        return Err(unsupported(format!(
            "{components} components per pixel; only scalar (1) images are taken"
        )));
    }
    let scalar = ScalarType::from_code(scalar_code).ok_or_else(|| {
        unsupported(format!(
            "scalar type {scalar_code}; only int8 (2), uint8 (3), int16 (4), uint16 (5) are taken"
        ))
    })?;
    if scalar.bytes() > 1 && !(1..=2).contains(&endian) {
        return Err(bad(format!(
            "endian {endian}; expected 1 (big) or 2 (little)"
        )));
    }
    if size.contains(&0) || sub.contains(&0) {
        return Err(bad(format!(
            "zero in size {size:?} or subvolume size {sub:?}"
        )));
    }
    for axis in 0..3 {
        if off[axis] as u32 + sub[axis] as u32 > size[axis] as u32 {
            return Err(bad(format!(
                "subvolume offset {off:?} + size {sub:?} reaches outside the image size {size:?}"
            )));
        }
    }
    if size[2] != 1 {
        return Err(unsupported(format!(
            "a volume of {} slices; only 2-D images (RK = 1) are taken",
            size[2]
        )));
    }
    let full = size[0] as u64 * size[1] as u64;
    if full > MAX_IMAGE_PIXELS {
        return Err(Reject::new(
            RejectReason::TooLarge,
            format!(
                "image {}x{} is over the {MAX_IMAGE_PIXELS}-pixel limit",
                size[0], size[1]
            ),
        ));
    }
    let data = &c[IMAGE_HEADER_SIZE..];
    let want = sub[0] as usize * sub[1] as usize * scalar.bytes();
    if data.len() != want {
        return Err(Reject::new(
            RejectReason::ImageSizeMismatch,
            format!(
                "{}x{} subvolume of {}-byte pixels needs {want} bytes of data, the message has {}",
                sub[0],
                sub[1],
                scalar.bytes(),
                data.len()
            ),
        ));
    }
    let norm = |k: usize| (m[k] * m[k] + m[k + 1] * m[k + 1] + m[k + 2] * m[k + 2]).sqrt();
    let (si, sj) = (norm(0), norm(3));
    let spacing_mm = (si.is_finite() && sj.is_finite() && si > 0.0 && sj > 0.0).then_some((si, sj));
    Ok(Image {
        width: size[0],
        height: size[1],
        sub_x: off[0],
        sub_y: off[1],
        sub_w: sub[0],
        sub_h: sub[1],
        scalar,
        coordinate,
        spacing_mm,
        pixels: to_gray8(data, scalar, endian == 1),
    })
}

/// Pixels to 8-bit gray. uint8 as is; int8 shifted by +128 (-128 -> 0,
/// 127 -> 255); 16-bit by `scale_to_u8`.
fn to_gray8(data: &[u8], scalar: ScalarType, big_endian: bool) -> Vec<u8> {
    match scalar {
        ScalarType::Uint8 => data.to_vec(),
        ScalarType::Int8 => data.iter().map(|&b| b ^ 0x80).collect(),
        ScalarType::Uint16 | ScalarType::Int16 => {
            let signed = scalar == ScalarType::Int16;
            let values: Vec<i32> = data
                .chunks_exact(2)
                .map(|p| {
                    let raw = if big_endian {
                        u16::from_be_bytes([p[0], p[1]])
                    } else {
                        u16::from_le_bytes([p[0], p[1]])
                    };
                    if signed {
                        raw as i16 as i32
                    } else {
                        raw as i32
                    }
                })
                .collect();
            scale_to_u8(&values)
        }
    }
}

/// The 16-bit rule: min-max of the pixels in the message, so the darkest
/// becomes 0 and the brightest 255: `round((v - min) * 255 / (max - min))`;
/// a constant image becomes all 0. (The same range normalisation the
/// preprocessing applies to 16-bit video frames.)
pub fn scale_to_u8(values: &[i32]) -> Vec<u8> {
    let (lo, hi) = values
        .iter()
        .fold((i32::MAX, i32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let range = hi as i64 - lo as i64;
    if range <= 0 {
        return vec![0; values.len()];
    }
    values
        .iter()
        .map(|&v| (((v as i64 - lo as i64) * 255 + range / 2) / range) as u8)
        .collect()
}

/// Counts of what a decoder saw: messages by outcome and rejects by reason.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DecodeStats {
    /// Messages decoded whole (images and skipped types).
    pub messages: u64,
    pub images: u64,
    /// Valid messages of other types, skipped.
    pub skipped: u64,
    rejects: [u64; RejectReason::ALL.len()],
}

impl DecodeStats {
    pub fn record(&mut self, outcome: &Result<Message, Reject>) {
        match outcome {
            Ok(m) => {
                self.messages += 1;
                match m.body {
                    Body::Image(_) => self.images += 1,
                    Body::Skipped => self.skipped += 1,
                }
            }
            Err(r) => self.reject(r.reason),
        }
    }
    pub fn reject(&mut self, reason: RejectReason) {
        self.rejects[reason.index()] += 1;
    }
    pub fn rejected(&self, reason: RejectReason) -> u64 {
        self.rejects[reason.index()]
    }
    pub fn rejected_total(&self) -> u64 {
        self.rejects.iter().sum()
    }
}

impl fmt::Display for DecodeStats {
    /// One line: `12 messages (10 images, 2 other types skipped), rejected:
    /// 1 crc mismatch, 1 truncated` (or `rejected: none`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} messages ({} images, {} other types skipped), rejected: ",
            self.messages, self.images, self.skipped
        )?;
        let parts: Vec<String> = RejectReason::ALL
            .iter()
            .filter(|r| self.rejected(**r) > 0)
            .map(|r| format!("{} {}", self.rejected(*r), r.name()))
            .collect();
        if parts.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&parts.join(", "))
        }
    }
}

/// Cuts a byte stream into messages. Push bytes as they arrive and take
/// messages until `next_message` says it needs more. A header whose framing cannot
/// be trusted (`RejectReason::is_fatal`) poisons the decoder: the next
/// message boundary is unknown, so it yields nothing more; check
/// [`StreamDecoder::poisoned`] after a reject. The one exception: a valid
/// header of a known type whose body is over [`MAX_BODY_SIZE`] but at most
/// [`MAX_SKIP_SIZE`] is skipped whole (its bytes CRC-checked as they are
/// discarded, never buffered) and rejected as too large, and the stream
/// goes on; if its CRC does not match, the header was not a message and
/// the decoder is poisoned.
#[derive(Debug, Default)]
pub struct StreamDecoder {
    buf: Vec<u8>,
    header: Option<Header>,
    poisoned: Option<Reject>,
    pub stats: DecodeStats,
    /// The oversized message being skipped: its header, the body bytes
    /// still to come, and the CRC of those seen so far.
    skip: Option<(Header, u64, u64)>,
}

/// CRC-64 of `data` continuing from `crc` (as [`crc64`] over the whole).
fn crc64_more(crc: u64, data: &[u8]) -> u64 {
    data.iter().fold(crc, |crc, &b| {
        CRC64_TABLE[(((crc >> 56) as u8) ^ b) as usize] ^ (crc << 8)
    })
}

impl StreamDecoder {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn push(&mut self, data: &[u8]) {
        if self.poisoned.is_some() {
            return;
        }
        let mut data = data;
        if let Some((_, left, crc)) = &mut self.skip {
            let n = (*left).min(data.len() as u64) as usize;
            *crc = crc64_more(*crc, &data[..n]);
            *left -= n as u64;
            data = &data[n..];
        }
        self.buf.extend_from_slice(data);
    }

    /// Bytes still missing before the current message is whole (at least 1
    /// when it needs more; 0 when a message or reject is ready). Lets a
    /// reader size its reads so the buffer never holds much more than one
    /// message.
    pub fn wanted(&self) -> usize {
        if let Some((_, left, _)) = &self.skip {
            return usize::try_from(*left).unwrap_or(usize::MAX);
        }
        let need = match &self.header {
            None => HEADER_SIZE,
            Some(h) => HEADER_SIZE + h.body_size as usize,
        };
        need.saturating_sub(self.buf.len())
    }

    /// Whether bytes of an unfinished message are buffered.
    pub fn in_message(&self) -> bool {
        !self.buf.is_empty() || self.skip.as_ref().is_some_and(|(_, left, _)| *left > 0)
    }

    /// The fatal reject that stopped this decoder, if any.
    pub fn poisoned(&self) -> Option<&Reject> {
        self.poisoned.as_ref()
    }

    /// The next message or reject; `None` when more bytes are needed (or
    /// the decoder is poisoned).
    pub fn next_message(&mut self) -> Option<Result<Message, Reject>> {
        if self.poisoned.is_some() {
            return None;
        }
        if let Some((h, left, crc)) = &self.skip {
            if *left > 0 {
                return None;
            }
            let (h, crc) = (h.clone(), *crc);
            self.skip = None;
            let size = h.body_size;
            if crc != h.crc {
                let r = Reject::new(
                    RejectReason::CrcMismatch,
                    format!(
                        "the header announced a {size}-byte body (over the {MAX_BODY_SIZE}-byte \
                         limit) whose CRC-64 is {crc:#018x}, not the header's {:#018x}: not a \
                         message, so the framing is lost",
                        h.crc
                    ),
                )
                .of(&h.type_name);
                self.stats.reject(r.reason);
                self.buf = Vec::new();
                self.poisoned = Some(r.clone());
                return Some(Err(r));
            }
            let r = Reject::new(
                RejectReason::TooLarge,
                format!(
                    "body size {size} bytes is over the {MAX_BODY_SIZE}-byte limit; the message \
                     (CRC-64 checked) was skipped whole and the stream goes on"
                ),
            )
            .of(&h.type_name);
            self.stats.reject(r.reason);
            return Some(Err(r));
        }
        if self.header.is_none() {
            if self.buf.len() < HEADER_SIZE {
                return None;
            }
            match Header::parse(&self.buf[..HEADER_SIZE]) {
                Ok(h) => self.header = Some(h),
                Err(r)
                    if r.reason == RejectReason::TooLarge
                        && r.type_name.as_deref().is_some_and(is_known_type) =>
                {
                    let h = Header::parse_unbounded(&self.buf[..HEADER_SIZE])
                        .expect("parsed but for its size");
                    if h.body_size <= MAX_SKIP_SIZE {
                        let rest = self.buf.split_off(HEADER_SIZE);
                        self.buf = Vec::new();
                        self.skip = Some((h.clone(), h.body_size, 0));
                        self.push(&rest);
                        return self.next_message();
                    }
                    self.stats.reject(r.reason);
                    self.buf = Vec::new();
                    self.poisoned = Some(r.clone());
                    return Some(Err(r));
                }
                Err(r) => {
                    self.stats.reject(r.reason);
                    self.buf = Vec::new();
                    self.poisoned = Some(r.clone());
                    return Some(Err(r));
                }
            }
        }
        let size = self.header.as_ref().map_or(0, |h| h.body_size as usize);
        if self.buf.len() < HEADER_SIZE + size {
            return None;
        }
        let header = self.header.take()?;
        let out = decode_body(header, &self.buf[HEADER_SIZE..HEADER_SIZE + size]);
        self.buf.drain(..HEADER_SIZE + size);
        self.stats.record(&out);
        Some(out)
    }

    /// The stream ended: an unfinished message is counted as truncated and
    /// returned; the decoder is then empty.
    pub fn finish(&mut self) -> Option<Reject> {
        if self.buf.is_empty() {
            return None;
        }
        let detail = match &self.header {
            Some(h) => format!(
                "stream ended {} bytes into a {}-byte message",
                self.buf.len(),
                HEADER_SIZE as u64 + h.body_size
            ),
            None => format!(
                "stream ended {} bytes into a {HEADER_SIZE}-byte header",
                self.buf.len()
            ),
        };
        let mut r = Reject::new(RejectReason::Truncated, detail);
        r.type_name = self.header.take().map(|h| h.type_name);
        self.buf.clear();
        self.stats.reject(r.reason);
        Some(r)
    }
}

/// Builds whole messages: what test peers, seed corpora and benches need to
/// produce valid (or deliberately broken) input.
pub mod encode {
    use super::*;

    /// An IMAGE to encode: geometry and raw pixel data as they go on the wire.
    #[derive(Debug, Clone)]
    pub struct ImageSpec {
        pub size: [u16; 3],
        pub sub_offset: [u16; 3],
        pub sub_size: [u16; 3],
        pub scalar_code: u8,
        pub components: u8,
        /// 1 big, 2 little.
        pub endian: u8,
        /// Spacing along i and j in mm (matrix columns (si,0,0), (0,sj,0)).
        pub spacing_mm: (f32, f32),
        /// Raw pixel bytes of the subvolume.
        pub data: Vec<u8>,
    }

    impl ImageSpec {
        /// A full 8-bit image.
        pub fn gray8(width: u16, height: u16, pixels: Vec<u8>) -> Self {
            ImageSpec {
                size: [width, height, 1],
                sub_offset: [0, 0, 0],
                sub_size: [width, height, 1],
                scalar_code: 3,
                components: 1,
                endian: 2,
                spacing_mm: (1.0, 1.0),
                data: pixels,
            }
        }
        /// A full 16-bit unsigned image, little-endian on the wire.
        pub fn gray16(width: u16, height: u16, pixels: &[u16]) -> Self {
            let mut s = Self::gray8(width, height, Vec::new());
            s.scalar_code = 5;
            s.data = pixels.iter().flat_map(|v| v.to_le_bytes()).collect();
            s
        }

        /// The IMAGE content: 72-byte image header and data.
        pub fn content(&self) -> Vec<u8> {
            let mut c = Vec::with_capacity(IMAGE_HEADER_SIZE + self.data.len());
            c.extend_from_slice(&1u16.to_be_bytes());
            c.extend_from_slice(&[self.components, self.scalar_code, self.endian, 2]);
            for v in self.size {
                c.extend_from_slice(&v.to_be_bytes());
            }
            let (si, sj) = self.spacing_mm;
            let matrix = [si, 0.0, 0.0, 0.0, sj, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
            for v in matrix {
                c.extend_from_slice(&v.to_be_bytes());
            }
            for v in self.sub_offset.iter().chain(self.sub_size.iter()) {
                c.extend_from_slice(&v.to_be_bytes());
            }
            c.extend_from_slice(&self.data);
            c
        }
    }

    /// A whole message of header `version` 1 or 2 around `content`; version
    /// 2 gets an extended header and the given metadata (key, value) pairs.
    pub fn message(
        version: u16,
        type_name: &str,
        device_name: &str,
        timestamp: u64,
        content: &[u8],
        metadata: &[(&str, &str)],
    ) -> Vec<u8> {
        let mut body = Vec::new();
        if version >= 2 {
            let mut meta_header = (metadata.len() as u16).to_be_bytes().to_vec();
            let mut meta = Vec::new();
            for (k, v) in metadata {
                meta_header.extend_from_slice(&(k.len() as u16).to_be_bytes());
                meta_header.extend_from_slice(&3u16.to_be_bytes());
                meta_header.extend_from_slice(&(v.len() as u32).to_be_bytes());
                meta.extend_from_slice(k.as_bytes());
                meta.extend_from_slice(v.as_bytes());
            }
            body.extend_from_slice(&(EXT_HEADER_SIZE as u16).to_be_bytes());
            body.extend_from_slice(&(meta_header.len() as u16).to_be_bytes());
            body.extend_from_slice(&(meta.len() as u32).to_be_bytes());
            body.extend_from_slice(&7u32.to_be_bytes());
            body.extend_from_slice(content);
            body.extend_from_slice(&meta_header);
            body.extend_from_slice(&meta);
        } else {
            body.extend_from_slice(content);
        }
        let header = Header {
            version,
            type_name: type_name.into(),
            device_name: device_name.into(),
            timestamp,
            body_size: body.len() as u64,
            crc: crc64(&body),
        };
        let mut out = header.encode().to_vec();
        out.extend_from_slice(&body);
        out
    }

    /// A 32.32 fixed-point timestamp from seconds.
    pub fn timestamp(seconds: f64) -> u64 {
        let whole = seconds.floor();
        ((whole as u64) << 32) | (((seconds - whole) * 4_294_967_296.0) as u64 & 0xFFFF_FFFF)
    }
}

#[cfg(test)]
mod tests;
