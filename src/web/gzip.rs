//! Pages compressed from pieces. A participant's training or test page is
//! mostly its scenes (about 10 KB of SVG each), which are the same for
//! every participant; compressing the whole page on every request was most
//! of a page view's cost. So each scene is compressed once, when the plan
//! is installed, into deflate blocks that end on a byte boundary (a sync
//! flush), and a page is one gzip member made of its own text, compressed
//! per request, and those blocks, joined. Deflate allows this: blocks are
//! independent of where they start, a compressed block may only refer back
//! to its own piece's bytes, and the last block of the page carries the
//! final bit. The gzip trailer's CRC-32 is the pieces' CRCs combined.

use std::cell::RefCell;

use flate2::{Compress, Compression, FlushCompress, Status};

/// Text compressed once: its deflate blocks (not final, ending on a byte
/// boundary), its CRC-32 and length, and the text itself for clients that
/// do not take gzip.
#[derive(Debug, Clone)]
pub struct Piece {
    pub text: String,
    blocks: Vec<u8>,
    crc: crc32fast::Hasher,
}

impl Piece {
    /// Compresses `text` at the best level (it is done once).
    pub fn new(text: String) -> Piece {
        let mut c = Compress::new(Compression::best(), false);
        let mut blocks = Vec::with_capacity(text.len() / 3 + 64);
        deflate_into(&mut c, text.as_bytes(), &mut blocks, FlushCompress::Sync);
        let mut crc = crc32fast::Hasher::new();
        crc.update(text.as_bytes());
        Piece { text, blocks, crc }
    }

    /// Size of its compressed blocks in bytes.
    pub fn compressed_len(&self) -> usize {
        self.blocks.len()
    }
}

/// A part of a page: text of this request, or a piece compressed before.
#[derive(Debug, Clone, Copy)]
pub enum Part<'a> {
    Text(&'a str),
    Piece(&'a Piece),
}

/// The page's bytes, uncompressed.
pub fn join_plain(parts: &[Part<'_>]) -> String {
    let mut out = String::with_capacity(
        parts
            .iter()
            .map(|p| match p {
                Part::Text(t) => t.len(),
                Part::Piece(p) => p.text.len(),
            })
            .sum(),
    );
    for p in parts {
        match p {
            Part::Text(t) => out.push_str(t),
            Part::Piece(p) => out.push_str(&p.text),
        }
    }
    out
}

/// The header of a gzip member: deflate, no name, no time, unknown system.
const GZIP_HEADER: [u8; 10] = [0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 0xff];

thread_local! {
    /// The per-request text's compressor, reused (a new one allocates
    /// its window and tables).
    static FAST: RefCell<Compress> = RefCell::new(Compress::new(Compression::fast(), false));
}

/// The page as one gzip member: its text compressed now (fast level), its
/// pieces' blocks as they are.
pub fn join_gzip(parts: &[Part<'_>]) -> Vec<u8> {
    let size: usize = parts
        .iter()
        .map(|p| match p {
            Part::Text(t) => t.len() / 2 + 64,
            Part::Piece(p) => p.blocks.len(),
        })
        .sum();
    let mut out = Vec::with_capacity(GZIP_HEADER.len() + size + 16);
    out.extend_from_slice(&GZIP_HEADER);
    let mut crc = crc32fast::Hasher::new();
    let mut len: u64 = 0;
    FAST.with(|c| {
        let mut c = c.borrow_mut();
        for part in parts {
            match part {
                Part::Text(t) => {
                    c.reset();
                    deflate_into(&mut c, t.as_bytes(), &mut out, FlushCompress::Sync);
                    crc.update(t.as_bytes());
                    len += t.len() as u64;
                }
                Part::Piece(p) => {
                    out.extend_from_slice(&p.blocks);
                    crc.combine(&p.crc);
                    len += p.text.len() as u64;
                }
            }
        }
    });
    // The final block: empty, fixed Huffman codes (BFINAL=1, BTYPE=01,
    // then the end-of-block code 0000000), padded to the byte: 0x03 0x00.
    out.extend_from_slice(&[0x03, 0x00]);
    out.extend_from_slice(&crc.finalize().to_le_bytes());
    // ISIZE is the length modulo 2^32 (RFC 1952).
    out.extend_from_slice(&((len & 0xffff_ffff) as u32).to_le_bytes());
    out
}

/// Compresses all of `input` into `out` with `flush` (sync: the blocks end
/// on a byte boundary and are not final).
fn deflate_into(c: &mut Compress, input: &[u8], out: &mut Vec<u8>, flush: FlushCompress) {
    let start = c.total_in();
    loop {
        out.reserve(input.len() / 2 + 128);
        let consumed = (c.total_in() - start) as usize;
        let status = c
            .compress_vec(&input[consumed..], out, flush)
            .expect("deflating bytes in memory cannot fail");
        let all_in = (c.total_in() - start) as usize == input.len();
        // A flush is complete when the compressor left room in the output.
        if all_in && (out.len() < out.capacity() || status == Status::StreamEnd) {
            return;
        }
    }
}

/// Whether an `Accept-Encoding` header takes gzip (RFC 9110 §12.5.3:
/// `gzip` or `*` with a non-zero quality).
pub fn accepts_gzip(header: Option<&str>) -> bool {
    let Some(header) = header else {
        return false;
    };
    header.split(',').any(|item| {
        let mut fields = item.split(';').map(str::trim);
        let name = fields.next().unwrap_or("");
        let quality = fields
            .filter_map(|f| f.strip_prefix("q=").or_else(|| f.strip_prefix("Q=")))
            .map(|q| q.trim().parse::<f64>().unwrap_or(0.0))
            .next()
            .unwrap_or(1.0);
        (name.eq_ignore_ascii_case("gzip") || name == "*") && quality > 0.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn gunzip(bytes: &[u8]) -> String {
        let mut out = String::new();
        flate2::read::GzDecoder::new(bytes)
            .read_to_string(&mut out)
            .expect("a valid gzip member");
        out
    }

    #[test]
    fn joined_pieces_decompress_to_the_joined_text() {
        let scene = Piece::new("<svg>".to_string() + &"<path d=\"M0 0L1 1\"/>".repeat(500));
        let other = Piece::new("<svg id=\"b\">".repeat(300));
        let parts = [
            Part::Text("<!doctype html><p>head</p>"),
            Part::Piece(&scene),
            Part::Text("<p>between</p>"),
            Part::Piece(&other),
            Part::Piece(&scene),
            Part::Text(""),
            Part::Text("<form>tail</form>"),
        ];
        let gz = join_gzip(&parts);
        assert_eq!(gunzip(&gz), join_plain(&parts));
        assert!(
            gz.len() < join_plain(&parts).len() / 5,
            "{} bytes",
            gz.len()
        );
        // The trailer's length is the text's.
        let n = gz.len();
        let isize = u32::from_le_bytes(gz[n - 4..].try_into().unwrap());
        assert_eq!(isize as usize, join_plain(&parts).len());
    }

    #[test]
    fn a_page_of_text_only_or_of_nothing_is_valid_gzip() {
        assert_eq!(gunzip(&join_gzip(&[Part::Text("only text")])), "only text");
        assert_eq!(gunzip(&join_gzip(&[])), "");
        let long: String = (0..100_000)
            .map(|i| char::from(b'a' + (i % 26) as u8))
            .collect();
        assert_eq!(gunzip(&join_gzip(&[Part::Text(&long)])), long);
        let piece = Piece::new(long.clone());
        assert_eq!(gunzip(&join_gzip(&[Part::Piece(&piece)])), long);
    }

    #[test]
    fn accept_encoding_is_read_with_its_qualities() {
        assert!(accepts_gzip(Some("gzip, deflate, br, zstd")));
        assert!(accepts_gzip(Some("br;q=1.0, GZIP;q=0.5")));
        assert!(accepts_gzip(Some("*")));
        assert!(!accepts_gzip(Some("gzip;q=0")));
        assert!(!accepts_gzip(Some("br, deflate")));
        assert!(!accepts_gzip(Some("identity")));
        assert!(!accepts_gzip(None));
    }
}
