//! The fuzzer's seed corpus (`fuzz/seeds/igtl_decode/`) is made here from
//! the encoder, so it stays a set of valid messages of every kind the
//! decoder takes: this test checks the committed files are exactly what the
//! encoder makes now and that each decodes. `SMG_WRITE_SEEDS=1 cargo test
//! --release --test igtl_seeds` rewrites them after a format change.

use std::path::Path;

use smg::frames::igtl::decode::encode::{message, timestamp, ImageSpec};
use smg::frames::igtl::decode::{decode_message, Body};

fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let ramp: Vec<u8> = (0..64u32).map(|i| (i * 4) as u8).collect();
    let mut spaced = ImageSpec::gray8(8, 8, ramp.clone());
    spaced.spacing_mm = (0.234, 0.234);
    let mut sub = ImageSpec::gray8(8, 8, vec![200; 4]);
    sub.sub_offset = [2, 3, 0];
    sub.sub_size = [2, 2, 1];
    let u16 = ImageSpec::gray16(4, 2, &[0, 100, 1000, 10000, 20000, 30000, 40000, 65535]);
    let mut i16be = ImageSpec::gray16(2, 2, &[0; 4]);
    i16be.scalar_code = 4;
    i16be.endian = 1;
    i16be.data = [-300i16, -1, 0, 300]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    let ts = timestamp(1_700_000_000.25);
    vec![
        (
            "v1_uint8.bin",
            message(1, "IMAGE", "Image_Reference", ts, &spaced.content(), &[]),
        ),
        (
            "v2_uint8_metadata.bin",
            message(
                2,
                "IMAGE",
                "Image_Reference",
                ts,
                &spaced.content(),
                &[("Sender", "smg seeds")],
            ),
        ),
        (
            "v1_subvolume.bin",
            message(1, "IMAGE", "", 0, &sub.content(), &[]),
        ),
        (
            "v2_uint16.bin",
            message(2, "IMAGE", "Probe", ts, &u16.content(), &[]),
        ),
        (
            "v1_int16_big_endian.bin",
            message(1, "IMAGE", "Probe", ts, &i16be.content(), &[]),
        ),
        (
            "v1_status_then_image.bin",
            [
                message(1, "STATUS", "Server", ts, &[0u8; 30], &[]),
                message(1, "IMAGE", "Image_Reference", ts, &spaced.content(), &[]),
            ]
            .concat(),
        ),
    ]
}

#[test]
fn committed_seeds_are_what_the_encoder_makes_and_decode() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/igtl_decode");
    let write = std::env::var_os("SMG_WRITE_SEEDS").is_some();
    for (name, bytes) in seeds() {
        let (m, n) = decode_message(&bytes).unwrap_or_else(|r| panic!("{name}: {r}"));
        assert!(n <= bytes.len());
        let last = if n < bytes.len() {
            decode_message(&bytes[n..]).unwrap().0
        } else {
            m
        };
        assert!(matches!(last.body, Body::Image(_)), "{name}");
        let path = dir.join(name);
        if write {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &bytes).unwrap();
        }
        let committed = std::fs::read(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run SMG_WRITE_SEEDS=1 cargo test --release --test igtl_seeds",
                path.display()
            )
        });
        assert!(
            committed == bytes,
            "{name}: committed seed differs from the encoder's"
        );
    }
}
