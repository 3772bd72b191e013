//! The report's typeface inside the page (issue 17: a report a lab files shows the same on
//! every machine, with no network): DejaVu Sans regular and bold, subset to Latin, Greek,
//! punctuation, arrows and mathematical operators (`fonts/README.md` has the command and the
//! licence), as WOFF2 data URLs in `@font-face` rules. A character outside the subset (a
//! campaign named in Japanese) falls back to the reader's sans-serif.

use std::sync::OnceLock;

static REGULAR: &[u8] = include_bytes!("fonts/DejaVuSans-subset.woff2");
static BOLD: &[u8] = include_bytes!("fonts/DejaVuSans-Bold-subset.woff2");

/// The family name the report's style uses.
pub const FAMILY: &str = "Paracal Report Sans";

/// The `@font-face` rules, built once.
pub fn faces() -> &'static str {
    static FACES: OnceLock<String> = OnceLock::new();
    FACES.get_or_init(|| {
        [(REGULAR, 400), (BOLD, 700)]
            .iter()
            .map(|(data, weight)| {
                format!(
                    "@font-face{{font-family:'{FAMILY}';font-weight:{weight};font-style:normal;\
                     src:url(data:font/woff2;base64,{}) format('woff2')}}",
                    base64(data)
                )
            })
            .collect()
    })
}

/// Standard base64 (RFC 4648, with padding).
fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(ALPHABET[((n >> shift) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc_4648_test_vectors() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn both_faces_are_woff2_inside_the_rules() {
        for data in [REGULAR, BOLD] {
            assert_eq!(&data[..4], b"wOF2");
        }
        let f = faces();
        assert_eq!(f.matches("@font-face").count(), 2);
        assert!(f.contains("font-weight:700") && f.contains("data:font/woff2;base64,d09GMg"));
        // The page's style asks for this family first.
        assert!(super::super::STYLE.contains(&format!("font:14px/1.45 '{FAMILY}'")));
    }
}
