//! A walk over a DICOM file's element headers before the DICOM parser reads it, refusing what
//! the parser would not survive:
//!
//! - a value (or pixel data fragment) that declares more bytes than follow its header: the
//!   parser allocates, and fills with zeros, the declared length before reading the value, so a
//!   1 kB file declaring a 4 GB element would take 4 GB of memory (and seconds to fill), once
//!   for every slice read in parallel;
//! - sequences nested more than [`MAX_DEPTH`] deep: the parser builds nested sequences by
//!   recursion, so a file nesting them thousands deep overflows the stack and aborts the
//!   process.
//!
//! The walk reads headers and skips values, following the parser (`dicom-parser` 0.10) step
//! by step so that it sees every header the parser will see: the file meta group in Explicit VR
//! Little Endian, as long as its group length says; VRs as the parser decodes them (from the
//! dictionary in Implicit VR, `UN` for unknown codes, which take a 32-bit length); sequences as
//! elements of VR SQ or of undefined length, their items and delimiters, and the ends of
//! defined lengths; encapsulated pixel data as PixelData of undefined length; and values that
//! the parser consumes only in whole numbers (an `AT` of 2 bytes consumes none, though the
//! parser counts it); and the parser's retyping of elements the dictionary gives as US or SS
//! to SS once it has read a non-zero PixelRepresentation, whatever their header says. Anything
//! else the parser refuses is left for it to report in its own words. The fuzz targets
//! `dicom_file` and `dicom_series` check that the two agree: a header the walk missed shows as
//! an allocation of the declared size.

use super::FORMAT;
use crate::IoError;
use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::StandardDataDictionary;
use dicom_transfer_syntax_registry::{TransferSyntaxIndex, TransferSyntaxRegistry};
use flate2::read::DeflateDecoder;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::ops::ControlFlow;
use std::path::Path;

/// The deepest nesting of sequences accepted. Real files nest a few levels (structured
/// reports perhaps a dozen).
pub(super) const MAX_DEPTH: usize = 64;

const IMPLICIT_VR_LITTLE_ENDIAN: &str = "1.2.840.10008.1.2";
const EXPLICIT_VR_BIG_ENDIAN: &str = "1.2.840.10008.1.2.2";

const UNDEFINED: u32 = u32::MAX;
const ITEM: (u16, u16) = (0xFFFE, 0xE000);
const ITEM_END: (u16, u16) = (0xFFFE, 0xE00D);
const SEQUENCE_END: (u16, u16) = (0xFFFE, 0xE0DD);
const PIXEL_DATA: (u16, u16) = (0x7FE0, 0x0010);

/// Whether an explicit VR has a 16-bit length (all others have a reserved `u16` and a 32-bit
/// length), as the parser decodes headers.
fn short_length(vr: VR) -> bool {
    use VR::*;
    matches!(
        vr,
        AE | AS
            | AT
            | CS
            | DA
            | DS
            | DT
            | FL
            | FD
            | IS
            | LO
            | LT
            | PN
            | SH
            | SL
            | SS
            | ST
            | TM
            | UI
            | UL
            | US
    )
}

/// The parser reads values of these VRs in whole numbers of this many bytes.
fn value_unit(vr: VR) -> u32 {
    use VR::*;
    match vr {
        US | OW | SS => 2,
        AT | FL | OF | SL | OL | UL => 4,
        FD | OD | SV | OV | UV => 8,
        _ => 1,
    }
}

/// One element or item header.
struct Header {
    tag: (u16, u16),
    vr: VR,
    len: u32,
}

/// An open sequence or item, as the parser tracks it.
struct Open {
    item: bool,
    pixel_data: bool,
    /// Its declared length.
    len: u32,
    /// The parser position where its defined length ends.
    end: Option<u64>,
}

/// Where the walked bytes come from.
enum Source {
    /// The file: values are skipped by seeking.
    File(BufReader<File>),
    /// The inflated data set of a deflated syntax: values are skipped by reading.
    Inflated(Box<DeflateDecoder<BufReader<File>>>),
    /// Nothing (only while switching from one to the other).
    Empty,
}

impl Read for Source {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Self::File(f) => f.read(buf),
            Self::Inflated(z) => z.read(buf),
            Self::Empty => Ok(0),
        }
    }
}

/// The byte stream walked: the data set of the file, or its inflated bytes.
struct Walker<'p> {
    path: &'p Path,
    from: Source,
    /// Bytes consumed from `from`.
    consumed: u64,
    /// The most bytes `from` can yield.
    limit: u64,
    /// The parser's position: header bytes and declared value lengths, which differs from
    /// `consumed` after a value the parser does not consume whole.
    position: u64,
    explicit: bool,
    big_endian: bool,
    /// What the parser learnt from the last PixelRepresentation it read: once it is non-zero,
    /// every element the dictionary gives as US or SS is read as SS, whatever its header says.
    signed_pixel_data: Option<bool>,
}

impl Walker<'_> {
    /// Fills `buf`; `Ok(false)` at a clean end of the stream before its first byte.
    fn read(&mut self, buf: &mut [u8]) -> io::Result<bool> {
        let mut n = 0;
        while n < buf.len() {
            match self.from.read(&mut buf[n..]) {
                Ok(0) if n == 0 => return Ok(false),
                Ok(0) => return Err(io::ErrorKind::UnexpectedEof.into()),
                Ok(got) => n += got,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.consumed += buf.len() as u64;
        self.position += buf.len() as u64;
        Ok(true)
    }

    fn read_all(&mut self, buf: &mut [u8]) -> io::Result<()> {
        if self.read(buf)? {
            Ok(())
        } else {
            Err(io::ErrorKind::UnexpectedEof.into())
        }
    }

    fn u16(&self, b: [u8; 2]) -> u16 {
        if self.big_endian {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        }
    }

    fn u32(&self, b: [u8; 4]) -> u32 {
        if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }

    fn tag(&mut self) -> io::Result<Option<(u16, u16)>> {
        let mut b = [0u8; 4];
        if !self.read(&mut b)? {
            return Ok(None);
        }
        Ok(Some((self.u16([b[0], b[1]]), self.u16([b[2], b[3]]))))
    }

    fn len32(&mut self) -> io::Result<u32> {
        let mut b = [0u8; 4];
        self.read_all(&mut b)?;
        Ok(self.u32(b))
    }

    /// An item header (tag and 32-bit length, no VR); `None` at the end of the stream.
    fn item_header(&mut self) -> io::Result<Option<((u16, u16), u32)>> {
        let Some(tag) = self.tag()? else {
            return Ok(None);
        };
        Ok(Some((tag, self.len32()?)))
    }

    /// An element header as the parser decodes it; `None` at the end of the stream.
    fn element_header(&mut self) -> io::Result<Option<Header>> {
        let Some(tag) = self.tag()? else {
            return Ok(None);
        };
        if tag.0 == 0xFFFE {
            // Items and delimiters have no VR, in either syntax.
            let len = self.len32()?;
            return Ok(Some(Header {
                tag,
                vr: VR::UN,
                len,
            }));
        }
        if !self.explicit {
            let len = self.len32()?;
            let vr = if tag == PIXEL_DATA || (tag.0 >> 8 == 0x60 && tag.1 == 0x3000) {
                VR::OW
            } else {
                StandardDataDictionary
                    .by_tag(Tag(tag.0, tag.1))
                    .map_or(VR::UN, |entry| entry.vr().relaxed())
            };
            let vr = self.signed_override(tag).unwrap_or(vr);
            return Ok(Some(Header { tag, vr, len }));
        }
        let mut code = [0u8; 2];
        self.read_all(&mut code)?;
        let vr = VR::from_binary(code).unwrap_or(VR::UN);
        let len = if short_length(vr) {
            let mut two = [0u8; 2];
            self.read_all(&mut two)?;
            u32::from(self.u16(two))
        } else {
            let mut reserved = [0u8; 2];
            self.read_all(&mut reserved)?;
            self.len32()?
        };
        Ok(Some(Header {
            tag,
            vr: self.signed_override(tag).unwrap_or(vr),
            len,
        }))
    }

    /// The parser's override of a decoded VR after a signed PixelRepresentation.
    fn signed_override(&self, tag: (u16, u16)) -> Option<VR> {
        let xs = StandardDataDictionary
            .by_tag(Tag(tag.0, tag.1))
            .is_some_and(|entry| entry.vr() == VirtualVr::Xs);
        (self.signed_pixel_data == Some(true) && xs).then_some(VR::SS)
    }

    /// Refuses a value of `len` bytes that the rest of the stream cannot hold.
    fn check_fits(&self, tag: (u16, u16), len: u32) -> Result<(), IoError> {
        let rest = self.limit.saturating_sub(self.consumed);
        if u64::from(len) > rest {
            return Err(IoError::parse(
                self.path,
                FORMAT,
                format!(
                    "element ({:04X},{:04X}) declares {len} bytes, but only {rest} follow it \
                     (a truncated file or a corrupt header)",
                    tag.0, tag.1
                ),
            ));
        }
        Ok(())
    }

    /// Skips the `consume` bytes of a value that the parser reads, counting `counted` in its
    /// position; the caller has checked that they fit in the stream.
    fn skip(&mut self, consume: u32, counted: u32) -> io::Result<()> {
        let want = u64::from(consume);
        let skipped = match &mut self.from {
            Source::File(f) => {
                f.seek_relative(i64::from(consume))?;
                want
            }
            from => io::copy(&mut from.take(want), &mut io::sink())?,
        };
        self.consumed += skipped;
        self.position += u64::from(counted);
        if skipped < want {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        Ok(())
    }
}

/// Checks `path` (a file that starts like DICOM) as the module docs say. With
/// `until_pixel_data`, the walk stops where the header scan's parser stops (the first
/// top-level tag from PixelData on). A file whose structure the parser will refuse anyway
/// passes.
pub(super) fn check_structure(path: &Path, until_pixel_data: bool) -> Result<(), IoError> {
    let mut file = File::open(path).map_err(|e| IoError::read(path, e))?;
    let file_len = file.metadata().map_err(|e| IoError::read(path, e))?.len();
    // The meta group follows `DICM` at byte 128 (after the preamble), or at 0 (none), where
    // the parser looks for it.
    let mut head = Vec::with_capacity(132);
    (&mut file)
        .take(132)
        .read_to_end(&mut head)
        .map_err(|e| IoError::read(path, e))?;
    let start = if head.get(128..132) == Some(b"DICM") {
        132
    } else if head.get(..4) == Some(b"DICM") {
        4
    } else {
        return Ok(());
    };
    file.seek(SeekFrom::Start(start))
        .map_err(|e| IoError::read(path, e))?;
    let mut walker = Walker {
        path,
        from: Source::File(BufReader::new(file)),
        consumed: 0,
        limit: file_len.saturating_sub(start),
        position: 0,
        explicit: true,
        big_endian: false,
        signed_pixel_data: None,
    };
    match walk(&mut walker, until_pixel_data) {
        Ok(Ok(())) | Err(_) => Ok(()),
        Ok(Err(refused)) => Err(refused),
    }
}

/// How the walk ends: `Ok(())` where the file passes (or the parser refuses it anyway, in
/// its own words), the refusal otherwise.
type Outcome = Result<(), IoError>;

/// The walk; an I/O error (a file cut inside a header) ends it, for the parser to report.
fn walk(w: &mut Walker, until_pixel_data: bool) -> io::Result<Outcome> {
    let syntax = match meta_group(w)? {
        ControlFlow::Continue(syntax) => syntax,
        ControlFlow::Break(outcome) => return Ok(outcome),
    };
    if !enter_data_set(w, &syntax) {
        return Ok(Ok(()));
    }
    // The parser's token loop (`DataSetReader::next`), values skipped.
    let mut tokens = Tokens::default();
    loop {
        if let ControlFlow::Break(outcome) = tokens.step(w, until_pixel_data)? {
            return Ok(outcome);
        }
    }
}

/// The file meta group: Explicit VR Little Endian, (0002,0000) first, then elements until
/// the group length is read. Continues with the transfer syntax's UID (empty when the group
/// names none).
fn meta_group(w: &mut Walker) -> io::Result<ControlFlow<Outcome, String>> {
    let Some(first) = w.element_header()? else {
        return Ok(ControlFlow::Break(Ok(())));
    };
    if first.tag != (0x0002, 0x0000) || first.len != 4 {
        return Ok(ControlFlow::Break(Ok(())));
    }
    let group_length = u64::from(w.len32()?);
    let meta_start = w.consumed;
    let mut syntax = String::new();
    while w.consumed - meta_start < group_length {
        let Some(h) = w.element_header()? else {
            return Ok(ControlFlow::Break(Ok(())));
        };
        if h.len == UNDEFINED {
            return Ok(ControlFlow::Break(Ok(())));
        }
        if let Err(refused) = w.check_fits(h.tag, h.len) {
            return Ok(ControlFlow::Break(Err(refused)));
        }
        if h.tag == (0x0002, 0x0010) {
            let mut uid = vec![0u8; h.len as usize];
            w.read_all(&mut uid)?;
            syntax = String::from_utf8_lossy(&uid)
                .trim_end_matches(|c: char| c == '\0' || c.is_whitespace())
                .to_string();
        } else {
            w.skip(h.len, h.len)?;
        }
    }
    Ok(ControlFlow::Continue(syntax))
}

/// Switches the walker to the data set in transfer syntax `syntax` (its byte order and VR
/// encoding; the inflated bytes of a deflated syntax, which deflate bounds); `false` for a
/// syntax the parser cannot read, which it refuses itself.
fn enter_data_set(w: &mut Walker, syntax: &str) -> bool {
    let Some(ts) = TransferSyntaxRegistry.get(syntax) else {
        return false;
    };
    if !ts.can_decode_dataset() {
        return false;
    }
    w.explicit = syntax != IMPLICIT_VR_LITTLE_ENDIAN;
    w.big_endian = syntax == EXPLICIT_VR_BIG_ENDIAN;
    let rest = w.limit.saturating_sub(w.consumed);
    if !ts.is_codec_free() && !ts.is_encapsulated_pixel_data() {
        if let Source::File(file) = std::mem::replace(&mut w.from, Source::Empty) {
            w.from = Source::Inflated(Box::new(DeflateDecoder::new(file)));
        }
        w.limit = rest.saturating_mul(crate::volume::MAX_DEFLATE_RATIO);
    } else {
        w.limit = rest;
    }
    w.consumed = 0;
    w.position = 0;
    true
}

/// Where a value of `len` bytes starting at parser position `at` ends; `None` when the
/// length is undefined.
fn defined_end(len: u32, at: u64) -> Option<u64> {
    (len != UNDEFINED).then(|| at + u64::from(len))
}

/// The parser's state between tokens.
#[derive(Default)]
struct Tokens {
    /// The open sequences and items, outermost first.
    open: Vec<Open>,
    /// Whether the next header is an item's or a delimiter's (inside a sequence).
    in_sequence: bool,
    /// Whether what is open may end here by its defined length.
    check_ends: bool,
    /// Whether the first item of encapsulated pixel data is next.
    first_pixel_item: bool,
    /// Whether the next pixel data item is the offset table.
    offset_table_next: bool,
}

impl Tokens {
    /// Reads one token; breaks with the walk's outcome where it ends.
    fn step(&mut self, w: &mut Walker, until_pixel_data: bool) -> io::Result<ControlFlow<Outcome>> {
        if let ControlFlow::Break(outcome) = self.close_ended(w.position) {
            return Ok(ControlFlow::Break(outcome));
        }
        let pixel_item = self.open.last().is_some_and(|o| o.item && o.pixel_data);
        let flow = if self.in_sequence {
            self.item_token(w)?
        } else if pixel_item {
            self.pixel_fragment(w)?
        } else {
            self.element_token(w, until_pixel_data)?
        };
        if flow.is_break() {
            return Ok(flow);
        }
        if self.open.len() > 2 * MAX_DEPTH {
            return Ok(ControlFlow::Break(Err(IoError::parse(
                w.path,
                FORMAT,
                format!("sequences are nested more than {MAX_DEPTH} deep; not read"),
            ))));
        }
        Ok(ControlFlow::Continue(()))
    }

    /// Closes what ends at parser position `position` by its defined length, one level at a
    /// time.
    fn close_ended(&mut self, position: u64) -> ControlFlow<Outcome> {
        while self.check_ends {
            match self.open.last() {
                Some(&Open {
                    item,
                    end: Some(end),
                    ..
                }) if end == position => {
                    self.in_sequence = item;
                    self.open.pop();
                }
                // The parser refuses the inconsistency.
                Some(&Open { end: Some(end), .. }) if end < position => {
                    return ControlFlow::Break(Ok(()));
                }
                _ => self.check_ends = false,
            }
        }
        ControlFlow::Continue(())
    }

    /// An item or a delimiter inside a sequence.
    fn item_token(&mut self, w: &mut Walker) -> io::Result<ControlFlow<Outcome>> {
        let Some((tag, len)) = w.item_header()? else {
            return Ok(ControlFlow::Break(Ok(())));
        };
        if std::mem::take(&mut self.first_pixel_item) {
            if tag == ITEM_END {
                return Ok(ControlFlow::Break(Ok(()))); // the parser refuses it here
            }
            self.offset_table_next = tag == ITEM && len > 0;
        }
        match tag {
            ITEM => {
                self.in_sequence = false;
                let pixel_data = self.open.last().is_some_and(|o| o.pixel_data);
                self.open.push(Open {
                    item: true,
                    pixel_data,
                    len,
                    end: defined_end(len, w.position),
                });
                self.check_ends = len == 0;
            }
            ITEM_END => {
                self.open.pop();
                self.in_sequence = true;
                self.check_ends = true;
            }
            SEQUENCE_END => {
                self.open.pop();
                self.in_sequence = false;
                self.check_ends = true;
            }
            _ => return Ok(ControlFlow::Break(Ok(()))), // the parser refuses a stray tag here
        }
        Ok(ControlFlow::Continue(()))
    }

    /// The value of an encapsulated pixel data item: the offset table (read as whole `u32`s)
    /// or a fragment, of the item's length; the parser refuses an undefined one.
    fn pixel_fragment(&mut self, w: &mut Walker) -> io::Result<ControlFlow<Outcome>> {
        let len = match self.open.last() {
            Some(o) if o.len != UNDEFINED => o.len,
            _ => return Ok(ControlFlow::Break(Ok(()))),
        };
        if let Err(refused) = w.check_fits(PIXEL_DATA, len) {
            return Ok(ControlFlow::Break(Err(refused)));
        }
        if std::mem::take(&mut self.offset_table_next) {
            w.skip(len - len % 4, len - len % 4)?;
        } else {
            w.skip(len, len)?;
        }
        self.check_ends = true;
        Ok(ControlFlow::Continue(()))
    }

    /// An element outside a sequence's item list: a sequence, pixel data or any element of
    /// undefined length opens, a delimiter closes, any other value is skipped.
    fn element_token(
        &mut self,
        w: &mut Walker,
        until_pixel_data: bool,
    ) -> io::Result<ControlFlow<Outcome>> {
        let Some(h) = w.element_header()? else {
            return Ok(ControlFlow::Break(Ok(())));
        };
        // The header scan reads up to PixelData: the parser stops at the first top-level
        // element, sequence or pixel data whose tag is not below it.
        let ignored = h.tag == ITEM_END && self.open.is_empty();
        if until_pixel_data && self.open.is_empty() && !ignored && h.tag >= PIXEL_DATA {
            return Ok(ControlFlow::Break(Ok(())));
        }
        match h {
            Header {
                vr: VR::SQ, len, ..
            } => {
                self.in_sequence = true;
                self.open.push(Open {
                    item: false,
                    pixel_data: false,
                    len,
                    end: defined_end(len, w.position),
                });
                self.check_ends = len == 0;
            }
            Header { tag: ITEM_END, .. } if self.open.is_empty() => {}
            Header { tag: ITEM_END, .. } => {
                self.in_sequence = true;
                self.open.pop();
                self.check_ends = true;
            }
            Header {
                tag,
                len: UNDEFINED,
                ..
            } => {
                self.in_sequence = true;
                let pixel_data = tag == PIXEL_DATA;
                if pixel_data {
                    self.first_pixel_item = true;
                }
                self.open.push(Open {
                    item: false,
                    pixel_data,
                    len: UNDEFINED,
                    end: None,
                });
            }
            Header { tag, vr, len } => {
                if let Err(refused) = w.check_fits(tag, len) {
                    return Ok(ControlFlow::Break(Err(refused)));
                }
                skip_value(w, tag, vr, len)?;
                self.check_ends = true;
            }
        }
        Ok(ControlFlow::Continue(()))
    }
}

/// Skips a value of `len` bytes (that fits in the stream) as the parser reads it: in whole
/// numbers of its VR's unit, remembering a PixelRepresentation's first value.
fn skip_value(w: &mut Walker, tag: (u16, u16), vr: VR, len: u32) -> io::Result<()> {
    let consume = len - len % value_unit(vr);
    if tag == (0x0028, 0x0103) && matches!(vr, VR::US | VR::OW) && len > 0 {
        // PixelRepresentation: the parser remembers its first value.
        w.signed_pixel_data = None;
        if consume >= 2 {
            let mut first = [0u8; 2];
            w.read_all(&mut first)?;
            w.position -= 2;
            w.signed_pixel_data = Some(w.u16(first) != 0);
            return w.skip(consume - 2, len);
        }
    }
    w.skip(consume, len)
}
