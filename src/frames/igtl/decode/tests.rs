//! Decoder tests on hand-built messages: CRC-64 against the reference
//! vectors, v1 and v2 IMAGE messages (8- and 16-bit, spacing, subvolume),
//! every rejection reason, and the streaming decoder's framing.

use super::encode::{message, timestamp, ImageSpec};
use super::*;

fn image_of(bytes: &[u8]) -> Image {
    match decode_message(bytes) {
        Ok((
            Message {
                body: Body::Image(img),
                ..
            },
            n,
        )) => {
            assert_eq!(n, bytes.len());
            img
        }
        other => panic!("expected an image, got {other:?}"),
    }
}

fn reject_of(bytes: &[u8]) -> Reject {
    match decode_message(bytes) {
        Err(r) => r,
        Ok(m) => panic!("expected a reject, got {m:?}"),
    }
}

fn ramp(n: usize) -> Vec<u8> {
    (0..n).map(|i| (i * 7 % 251) as u8).collect()
}

#[test]
fn crc64_matches_the_ecma_182_reference_vectors() {
    // The CRC-64/ECMA-182 catalogue check value (poly 0x42F0E1EBA9EA3693,
    // init 0, not reflected, no final XOR), which OpenIGTLink uses.
    assert_eq!(crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
    assert_eq!(crc64(b""), 0);
    // The first entries of the table in OpenIGTLink's igtl_util.c.
    assert_eq!(CRC64_TABLE[0], 0);
    assert_eq!(CRC64_TABLE[1], 0x42F0_E1EB_A9EA_3693);
    assert_eq!(CRC64_TABLE[2], 0x85E1_C3D7_53D4_6D26);
    assert_eq!(CRC64_TABLE[3], 0xC711_223C_FA3E_5BB5);
    assert_eq!(CRC64_TABLE[4], 0x4933_6645_0E42_ECDF);
}

#[test]
fn v1_uint8_image_with_spacing_and_timestamp() {
    let mut spec = ImageSpec::gray8(6, 4, ramp(24));
    spec.spacing_mm = (0.25, 0.5);
    let ts = timestamp(1_700_000_000.5);
    let bytes = message(1, "IMAGE", "Image_Reference", ts, &spec.content(), &[]);
    assert_eq!(bytes.len(), HEADER_SIZE + IMAGE_HEADER_SIZE + 24);
    let (m, _) = decode_message(&bytes).unwrap();
    assert_eq!(m.header.device_name, "Image_Reference");
    assert_eq!(m.message_id, None);
    assert!((m.header.timestamp_s() - 1_700_000_000.5).abs() < 1e-6);
    let img = image_of(&bytes);
    assert_eq!((img.width, img.height), (6, 4));
    assert!(img.is_full());
    assert_eq!(img.pixels, ramp(24));
    assert_eq!(img.spacing_mm, Some((0.25, 0.5)));
    assert_eq!(img.scalar, ScalarType::Uint8);
}

#[test]
fn spacing_is_the_norm_of_each_matrix_column() {
    let spec = ImageSpec::gray8(2, 2, vec![0; 4]);
    let mut c = spec.content();
    // A rotated frame: column i = (0.3, 0.4, 0) (norm 0.5), j = (0, 0, 2).
    let cols = [0.3f32, 0.4, 0.0, 0.0, 0.0, 2.0];
    for (k, v) in cols.iter().enumerate() {
        c[12 + 4 * k..16 + 4 * k].copy_from_slice(&v.to_be_bytes());
    }
    let img = image_of(&message(1, "IMAGE", "", 0, &c, &[]));
    let (si, sj) = img.spacing_mm.unwrap();
    assert!(
        (si - 0.5).abs() < 1e-6 && (sj - 2.0).abs() < 1e-6,
        "{si} {sj}"
    );
    // A zero column has no spacing rather than a zero one.
    c[12..24].fill(0);
    assert_eq!(
        image_of(&message(1, "IMAGE", "", 0, &c, &[])).spacing_mm,
        None
    );
}

#[test]
fn v2_image_skips_extended_header_and_metadata() {
    let spec = ImageSpec::gray8(3, 2, vec![9, 8, 7, 6, 5, 4]);
    let meta = [("Sender", "pyigtl"), ("ImageStatus", "OK")];
    let bytes = message(2, "IMAGE", "Probe", 0, &spec.content(), &meta);
    let (m, n) = decode_message(&bytes).unwrap();
    assert_eq!(n, bytes.len());
    assert_eq!(m.message_id, Some(7));
    assert_eq!(image_of(&bytes).pixels, vec![9, 8, 7, 6, 5, 4]);
    // Without metadata too.
    let bytes = message(2, "IMAGE", "Probe", 0, &spec.content(), &[]);
    assert_eq!(image_of(&bytes).pixels, vec![9, 8, 7, 6, 5, 4]);
}

#[test]
fn uint16_is_scaled_by_the_min_max_of_the_message() {
    let spec = ImageSpec::gray16(3, 1, &[1000, 2000, 3000]);
    assert_eq!(
        image_of(&message(1, "IMAGE", "", 0, &spec.content(), &[])).pixels,
        vec![0, 128, 255]
    );
    // Big-endian pixel data gives the same.
    let mut be = spec.clone();
    be.endian = 1;
    be.data = [1000u16, 2000, 3000]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    assert_eq!(
        image_of(&message(2, "IMAGE", "", 0, &be.content(), &[])).pixels,
        vec![0, 128, 255]
    );
    // A constant frame is black, not a division by zero.
    let flat = ImageSpec::gray16(2, 1, &[500, 500]);
    assert_eq!(
        image_of(&message(1, "IMAGE", "", 0, &flat.content(), &[])).pixels,
        vec![0, 0]
    );
    assert_eq!(
        scale_to_u8(&[0, 65535, 32767]),
        vec![0, 255, 127],
        "full range"
    );
}

#[test]
fn signed_scalars_map_their_range_upwards() {
    let mut s8 = ImageSpec::gray8(3, 1, vec![0x80, 0x00, 0x7f]); // -128, 0, 127
    s8.scalar_code = 2;
    assert_eq!(
        image_of(&message(1, "IMAGE", "", 0, &s8.content(), &[])).pixels,
        vec![0, 128, 255]
    );
    let mut s16 = ImageSpec::gray16(3, 1, &[0, 0, 0]);
    s16.scalar_code = 4;
    s16.data = [-100i16, 0, 100]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    assert_eq!(
        image_of(&message(1, "IMAGE", "", 0, &s16.content(), &[])).pixels,
        vec![0, 128, 255]
    );
}

#[test]
fn subvolume_is_placed_at_its_offset() {
    let mut spec = ImageSpec::gray8(4, 3, vec![1, 2, 3, 4]);
    spec.sub_offset = [1, 1, 0];
    spec.sub_size = [2, 2, 1];
    let img = image_of(&message(1, "IMAGE", "", 0, &spec.content(), &[]));
    assert!(!img.is_full());
    assert_eq!((img.width, img.height, img.sub_w, img.sub_h), (4, 3, 2, 2));
    let mut canvas = vec![0u8; 12];
    img.paint(&mut canvas);
    #[rustfmt::skip]
    assert_eq!(canvas, vec![
        0, 0, 0, 0,
        0, 1, 2, 0,
        0, 3, 4, 0,
    ]);
}

#[test]
fn other_known_types_are_skipped_unknown_ones_rejected() {
    let (m, _) = decode_message(&message(1, "STATUS", "", 0, &[0; 30], &[])).unwrap();
    assert_eq!(m.body, Body::Skipped);
    let (m, _) = decode_message(&message(2, "GET_IMAGE", "", 0, &[], &[])).unwrap();
    assert_eq!(m.body, Body::Skipped);
    let r = reject_of(&message(1, "FOOBAR", "", 0, &[1, 2, 3], &[]));
    assert_eq!(r.reason, RejectReason::UnknownType);
    assert!(r.to_string().contains("\"FOOBAR\""), "{r}");
    assert!(!r.reason.is_fatal());
}

#[test]
fn truncated_at_every_length() {
    let bytes = message(
        1,
        "IMAGE",
        "",
        0,
        &ImageSpec::gray8(4, 4, ramp(16)).content(),
        &[],
    );
    for len in 0..bytes.len() {
        let r = reject_of(&bytes[..len]);
        assert_eq!(r.reason, RejectReason::Truncated, "at {len}: {r}");
    }
}

#[test]
fn wrong_crc_is_rejected_and_named() {
    let mut bytes = message(
        1,
        "IMAGE",
        "",
        0,
        &ImageSpec::gray8(4, 4, ramp(16)).content(),
        &[],
    );
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    let r = reject_of(&bytes);
    assert_eq!(r.reason, RejectReason::CrcMismatch);
    assert_eq!(r.type_name.as_deref(), Some("IMAGE"));
    assert!(r.to_string().contains("header says"), "{r}");
}

#[test]
fn absurd_body_size_is_refused_from_the_header_alone() {
    let mut h = Header::parse(&message(1, "IMAGE", "", 0, &[], &[])).unwrap();
    for size in [u64::MAX, MAX_BODY_SIZE + 1] {
        h.body_size = size;
        let r = reject_of(&h.encode());
        assert_eq!(r.reason, RejectReason::TooLarge, "{r}");
        assert!(r.reason.is_fatal());
    }
    // Within the bound but more than the data: truncated, not a panic.
    h.body_size = MAX_BODY_SIZE;
    assert_eq!(reject_of(&h.encode()).reason, RejectReason::Truncated);
}

#[test]
fn bad_version_and_garbage_type_name() {
    let mut bytes = message(1, "IMAGE", "", 0, &[], &[]);
    bytes[1] = 9;
    assert_eq!(reject_of(&bytes).reason, RejectReason::BadVersion);
    let mut bytes = message(1, "IMAGE", "", 0, &[], &[]);
    bytes[3] = 0x07;
    assert_eq!(reject_of(&bytes).reason, RejectReason::BadTypeName);
    bytes[2..14].fill(0);
    assert_eq!(reject_of(&bytes).reason, RejectReason::BadTypeName);
}

#[test]
fn image_fields_inconsistent_with_the_body() {
    let ok = ImageSpec::gray8(4, 4, ramp(16));
    let enc = |s: &ImageSpec| message(1, "IMAGE", "", 0, &s.content(), &[]);
    let reason = |s: &ImageSpec| reject_of(&enc(s)).reason;

    let mut short = ok.clone();
    short.data.pop();
    assert_eq!(reason(&short), RejectReason::ImageSizeMismatch);
    let mut long = ok.clone();
    long.data.push(0);
    assert_eq!(reason(&long), RejectReason::ImageSizeMismatch);
    let mut sixteen = ok.clone();
    sixteen.scalar_code = 5; // 16-bit header over 8-bit data
    assert_eq!(reason(&sixteen), RejectReason::ImageSizeMismatch);

    let mut outside = ok.clone();
    outside.sub_offset = [3, 0, 0];
    outside.sub_size = [2, 4, 1];
    outside.data = vec![0; 8];
    assert_eq!(reason(&outside), RejectReason::BadImageHeader);
    let mut zero = ok.clone();
    zero.size = [0, 4, 1];
    assert_eq!(reason(&zero), RejectReason::BadImageHeader);
    let mut endian = ImageSpec::gray16(2, 2, &[1, 2, 3, 4]);
    endian.endian = 0;
    assert_eq!(reason(&endian), RejectReason::BadImageHeader);
    let mut cut = enc(&ok);
    // An IMAGE whose content is shorter than its image header.
    cut.truncate(HEADER_SIZE + 40);
    let body = cut[HEADER_SIZE..].to_vec();
    let bytes = message(1, "IMAGE", "", 0, &body, &[]);
    assert_eq!(reject_of(&bytes).reason, RejectReason::BadImageHeader);

    let mut float = ok.clone();
    float.scalar_code = 10;
    assert_eq!(reason(&float), RejectReason::UnsupportedImage);
    let mut rgb = ok.clone();
    rgb.components = 3;
    assert_eq!(reason(&rgb), RejectReason::UnsupportedImage);
    let mut volume = ok.clone();
    volume.size = [4, 4, 2];
    assert_eq!(reason(&volume), RejectReason::UnsupportedImage);

    // A 1-pixel subvolume of a huge image: refused before the canvas.
    let mut huge = ImageSpec::gray8(5000, 5000, vec![1]);
    huge.sub_size = [1, 1, 1];
    assert_eq!(reason(&huge), RejectReason::TooLarge);
}

#[test]
fn extended_header_sizes_that_do_not_fit() {
    let content = ImageSpec::gray8(2, 2, vec![0; 4]).content();
    let good = message(2, "IMAGE", "", 0, &content, &[("k", "v")]);
    let patch = |at: usize, val: &[u8]| {
        let mut body = good[HEADER_SIZE..].to_vec();
        body[at..at + val.len()].copy_from_slice(val);
        // Re-wrap as a version-1 body would double the extended header, so
        // rebuild the header by hand with a correct CRC.
        let h = Header {
            version: 2,
            type_name: "IMAGE".into(),
            device_name: String::new(),
            timestamp: 0,
            body_size: body.len() as u64,
            crc: crc64(&body),
        };
        let mut out = h.encode().to_vec();
        out.extend_from_slice(&body);
        out
    };
    for (at, val) in [
        (0usize, &[0u8, 4][..]),            // extended header size 4 < 12
        (0, &[0xff, 0xff][..]),             // larger than the body
        (2, &[0xff, 0xff][..]),             // metadata header larger than the rest
        (4, &[0xff, 0xff, 0xff, 0xff][..]), // metadata larger than the rest
    ] {
        let r = reject_of(&patch(at, val));
        assert_eq!(r.reason, RejectReason::BadExtendedHeader, "{r}");
    }
    let tiny = message(1, "IMAGE", "", 0, &[0; 5], &[]);
    let mut tiny2 = tiny.clone();
    tiny2[1] = 2;
    let body = tiny2[HEADER_SIZE..].to_vec();
    tiny2[50..58].copy_from_slice(&crc64(&body).to_be_bytes());
    assert_eq!(reject_of(&tiny2).reason, RejectReason::BadExtendedHeader);
}

#[test]
fn stream_decoder_cuts_a_byte_stream_into_messages() {
    let a = message(
        1,
        "IMAGE",
        "",
        timestamp(1.0),
        &ImageSpec::gray8(3, 3, ramp(9)).content(),
        &[],
    );
    let b = message(1, "STATUS", "", 0, &[0; 30], &[]);
    let mut c = message(
        2,
        "IMAGE",
        "",
        0,
        &ImageSpec::gray8(2, 2, vec![1; 4]).content(),
        &[],
    );
    let last = c.len() - 1;
    c[last] ^= 0xff; // CRC mismatch: skipped, framing intact
    let d = message(
        2,
        "IMAGE",
        "",
        timestamp(2.0),
        &ImageSpec::gray16(2, 1, &[0, 9]).content(),
        &[("a", "b")],
    );
    let stream: Vec<u8> = [a, b, c, d].concat();
    for chunk in [1usize, 7, 58, 1000] {
        let mut dec = StreamDecoder::new();
        let mut out = Vec::new();
        for part in stream.chunks(chunk) {
            dec.push(part);
            assert!(dec.wanted() > 0 || dec.in_message());
            while let Some(m) = dec.next_message() {
                out.push(m);
            }
        }
        assert_eq!(dec.finish(), None);
        assert_eq!(out.len(), 4, "chunk {chunk}");
        assert!(matches!(&out[0], Ok(Message { body: Body::Image(i), .. }) if i.pixels == ramp(9)));
        assert!(matches!(
            &out[1],
            Ok(Message {
                body: Body::Skipped,
                ..
            })
        ));
        assert!(matches!(&out[2], Err(r) if r.reason == RejectReason::CrcMismatch));
        assert!(
            matches!(&out[3], Ok(Message { body: Body::Image(i), .. }) if i.pixels == vec![0, 255])
        );
        assert_eq!(
            (dec.stats.messages, dec.stats.images, dec.stats.skipped),
            (3, 2, 1)
        );
        assert_eq!(dec.stats.rejected(RejectReason::CrcMismatch), 1);
        assert_eq!(
            dec.stats.to_string(),
            "3 messages (2 images, 1 other types skipped), rejected: 1 crc mismatch"
        );
    }
}

#[test]
fn stream_decoder_counts_a_message_cut_by_the_end_of_stream() {
    let a = message(
        1,
        "IMAGE",
        "",
        0,
        &ImageSpec::gray8(3, 3, ramp(9)).content(),
        &[],
    );
    let mut dec = StreamDecoder::new();
    dec.push(&a[..a.len() - 5]);
    assert!(dec.next_message().is_none());
    assert_eq!(dec.wanted(), 5);
    let r = dec.finish().unwrap();
    assert_eq!(r.reason, RejectReason::Truncated);
    assert!(
        r.detail.contains(&format!(
            "{} bytes into a {}-byte message",
            a.len() - 5,
            a.len()
        )),
        "{r}"
    );
    assert_eq!(dec.stats.rejected(RejectReason::Truncated), 1);
    assert!(!dec.in_message());
}

#[test]
fn stream_decoder_stops_on_lost_framing_without_buffering_the_body() {
    let mut h = Header::parse(&message(1, "IMAGE", "", 0, &[], &[])).unwrap();
    h.body_size = 1 << 40;
    let mut dec = StreamDecoder::new();
    dec.push(&h.encode());
    let r = dec.next_message().unwrap().unwrap_err();
    assert_eq!(r.reason, RejectReason::TooLarge);
    assert!(dec.poisoned().is_some());
    // Whatever follows is ignored, not buffered.
    dec.push(&[0u8; 4096]);
    assert!(dec.next_message().is_none());
    assert!(!dec.in_message());
    assert_eq!(dec.stats.rejected(RejectReason::TooLarge), 1);
    assert_eq!(dec.stats.rejected_total(), 1);
}

#[test]
fn timestamps_are_32_32_fixed_point() {
    let h = |ts: u64| Header {
        version: 1,
        type_name: "IMAGE".into(),
        device_name: String::new(),
        timestamp: ts,
        body_size: 0,
        crc: 0,
    };
    assert_eq!(h(0).timestamp_s(), 0.0);
    assert_eq!(h((5 << 32) | 0x8000_0000).timestamp_s(), 5.5);
    assert!((h(timestamp(12.345)).timestamp_s() - 12.345).abs() < 1e-9);
    assert_eq!(Header::parse(&h(77).encode()).unwrap().timestamp, 77);
}

#[test]
fn known_type_names() {
    for t in [
        "IMAGE",
        "TRANSFORM",
        "STT_TDATA",
        "RTS_IMAGE",
        "STRING",
        "POLYDATA",
    ] {
        assert!(is_known_type(t), "{t}");
    }
    for t in ["", "GET_", "IMAGES", "image", "FOO"] {
        assert!(!is_known_type(t), "{t}");
    }
}

#[test]
fn stream_decoder_skips_a_valid_oversized_message_whole_without_buffering_it() {
    let body = vec![3u8; MAX_BODY_SIZE as usize + 10];
    let mut h = Header::parse(&message(1, "IMAGE", "", 0, &[], &[])).unwrap();
    h.body_size = body.len() as u64;
    h.crc = crc64(&body);
    let next = message(
        1,
        "IMAGE",
        "",
        0,
        &ImageSpec::gray8(2, 2, vec![9; 4]).content(),
        &[],
    );
    let mut dec = StreamDecoder::new();
    dec.push(&h.encode());
    assert!(dec.next_message().is_none());
    for piece in body.chunks(1 << 20) {
        dec.push(piece);
        assert!(dec.buf.is_empty(), "the body is never buffered");
    }
    dec.push(&next);
    let r = dec.next_message().unwrap().unwrap_err();
    assert_eq!(r.reason, RejectReason::TooLarge);
    assert!(r.detail.contains("skipped whole"), "{r}");
    assert!(dec.poisoned().is_none());
    assert!(matches!(
        dec.next_message(),
        Some(Ok(Message {
            body: Body::Image(_),
            ..
        }))
    ));
    assert_eq!(dec.stats.rejected(RejectReason::TooLarge), 1);
    // Its CRC wrong: not a message; the framing is lost.
    let mut dec = StreamDecoder::new();
    h.crc ^= 1;
    dec.push(&h.encode());
    dec.push(&body);
    dec.push(&next);
    let r = dec.next_message().unwrap().unwrap_err();
    assert_eq!(r.reason, RejectReason::CrcMismatch);
    assert!(dec.poisoned().is_some());
    assert!(dec.next_message().is_none());
    // Over MAX_SKIP_SIZE: lost at once, as before.
    let mut dec = StreamDecoder::new();
    h.body_size = MAX_SKIP_SIZE + 1;
    dec.push(&h.encode());
    assert_eq!(
        dec.next_message().unwrap().unwrap_err().reason,
        RejectReason::TooLarge
    );
    assert!(dec.poisoned().is_some());
}
