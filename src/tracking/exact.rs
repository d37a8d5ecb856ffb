//! Floating-point numbers that survive JSON exactly, for saved tracker
//! state (`robust::AnchoredState`, `tracker::CursorFilterState`).
//!
//! A JSON number need not parse back to the very bits it was written from
//! (serde_json's default parser may be one unit in the last place off), and
//! it cannot hold NaN or infinities. These are written as strings in Rust's
//! shortest round-trip form (`{:?}`: `"0.1"`, `"-3.0e-5"`, `"NaN"`), which
//! `str::parse` reads back bit for bit (a NaN comes back as NaN, without
//! its payload bits, which no arithmetic result depends on).

use serde::{de, Deserialize, Deserializer, Serialize, Serializer};

/// An `f64` written exactly.
#[derive(Debug, Clone, Copy)]
pub struct F64(pub f64);

/// An `f32` written exactly.
#[derive(Debug, Clone, Copy)]
pub struct F32(pub f32);

// Equal means the same bits (any NaN equals any NaN): what "exactly"
// means here.
impl PartialEq for F64 {
    fn eq(&self, o: &Self) -> bool {
        self.0.to_bits() == o.0.to_bits() || (self.0.is_nan() && o.0.is_nan())
    }
}
impl PartialEq for F32 {
    fn eq(&self, o: &Self) -> bool {
        self.0.to_bits() == o.0.to_bits() || (self.0.is_nan() && o.0.is_nan())
    }
}

impl Serialize for F64 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{:?}", self.0))
    }
}
impl Serialize for F32 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{:?}", self.0))
    }
}

fn parse<'de, D: Deserializer<'de>, T: std::str::FromStr>(d: D, what: &str) -> Result<T, D::Error> {
    let s = String::deserialize(d)?;
    s.trim().parse().map_err(|_| {
        de::Error::custom(format!(
            "{s:?} is not {what} (written as a string, e.g. \"0.25\")"
        ))
    })
}

impl<'de> Deserialize<'de> for F64 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        parse(d, "a 64-bit floating-point number").map(F64)
    }
}
impl<'de> Deserialize<'de> for F32 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        parse(d, "a 32-bit floating-point number").map(F32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_comes_back_bit_for_bit() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut vals: Vec<f64> = vec![0.1, -0.0, 1e-310, f64::MAX, f64::NAN, f64::INFINITY];
        for _ in 0..2000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            vals.push(f64::from_bits(x));
        }
        for v in vals {
            let j = serde_json::to_string(&F64(v)).unwrap();
            let back: F64 = serde_json::from_str(&j).unwrap();
            assert_eq!(back, F64(v), "{j}");
            if !v.is_nan() {
                assert_eq!(back.0.to_bits(), v.to_bits(), "{j}");
            }
            let w = v as f32;
            let j = serde_json::to_string(&F32(w)).unwrap();
            let back: F32 = serde_json::from_str(&j).unwrap();
            assert_eq!(back, F32(w), "{j}");
            if !w.is_nan() {
                assert_eq!(back.0.to_bits(), w.to_bits(), "{j}");
            }
        }
        let e = serde_json::from_str::<F64>("\"zero\"").unwrap_err();
        assert!(e.to_string().contains("\"zero\" is not a 64-bit"), "{e}");
        assert!(serde_json::from_str::<F64>("0.5").is_err());
    }
}
