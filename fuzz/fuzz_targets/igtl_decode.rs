//! Fuzz target: arbitrary bytes into the OpenIGTLink decoder, once as one
//! buffer (`decode_message`, repeatedly over what it consumes) and once as
//! a stream cut into chunks whose sizes come from the input's first byte
//! (`StreamDecoder`). Neither may panic, and the stream must account for
//! every message it yields in its counters.
#![no_main]

use libfuzzer_sys::fuzz_target;
use smg::frames::igtl::decode::{decode_message, Body, StreamDecoder};

fuzz_target!(|data: &[u8]| {
    // Whole-buffer decoding, message after message.
    let mut rest = data;
    while let Ok((m, n)) = decode_message(rest) {
        assert!(n > 0 && n <= rest.len());
        if let Body::Image(img) = &m.body {
            assert_eq!(img.pixels.len(), img.sub_w as usize * img.sub_h as usize);
            let mut canvas = vec![0u8; img.width as usize * img.height as usize];
            img.paint(&mut canvas);
        }
        rest = &rest[n..];
    }

    // Streaming, in chunks of 1..=256 bytes.
    let chunk = data.first().map_or(1, |b| *b as usize + 1);
    let mut dec = StreamDecoder::new();
    let mut yielded = 0u64;
    for part in data.chunks(chunk) {
        dec.push(part);
        while let Some(out) = dec.next_message() {
            yielded += 1;
            let _ = out.map_err(|r| r.to_string());
        }
    }
    dec.finish();
    let s = &dec.stats;
    assert!(s.messages + s.rejected_total() >= yielded);
    assert_eq!(s.images + s.skipped, s.messages);
});
