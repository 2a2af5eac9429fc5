//! A sequence of fixed-size records of `f64` that stays in memory up to a limit and then
//! spills to an anonymous temporary file (deleted by the operating system when closed), read
//! back in chunks from the end: the smoother's forward pass and its reversed output.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};

use crate::ReconError;

/// Records kept in memory before spilling (each record is `width` values).
pub(crate) const MEMORY_RECORDS: usize = 1 << 20;
/// Records read back per chunk.
pub(crate) const CHUNK: usize = 1 << 14;

/// Fixed-width records, in memory or spilled. The memory part is a list of blocks of
/// up to [`CHUNK`] records allocated once each (no reallocation and copying as the record grows).
#[derive(Debug)]
pub(crate) struct Store {
    width: usize,
    blocks: Vec<Vec<f64>>,
    /// Records per block.
    block: usize,
    /// Records in the blocks.
    in_mem: usize,
    file: Option<BufWriter<File>>,
    /// Records in the file.
    in_file: usize,
    limit: usize,
}

fn io_error(e: std::io::Error) -> ReconError {
    ReconError::Numerical {
        what: "the smoother's temporary file".into(),
        reason: format!(
            "{e} (it needs about 270 bytes of disk per sample beyond the first million, 8 more per \
                 sensor)"
        ),
    }
}

impl Store {
    pub(crate) fn new(width: usize) -> Self {
        Self::with_limit(width, MEMORY_RECORDS)
    }

    pub(crate) fn with_limit(width: usize, limit: usize) -> Self {
        Self {
            width,
            blocks: Vec::new(),
            block: CHUNK.min(limit).max(1),
            in_mem: 0,
            file: None,
            in_file: 0,
            limit,
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.in_file + self.in_mem
    }

    /// Whether every record is in memory (nothing spilled).
    pub(crate) fn in_memory(&self) -> bool {
        self.in_file == 0
    }

    #[inline]
    pub(crate) fn push(&mut self, rec: &[f64]) -> Result<(), ReconError> {
        debug_assert_eq!(rec.len(), self.width);
        let cap = self.block * self.width;
        match self.blocks.last_mut() {
            Some(b) if b.len() < cap => b.extend_from_slice(rec),
            _ => {
                if self.in_mem >= self.limit {
                    self.spill()?;
                }
                let mut b = Vec::with_capacity(cap);
                b.extend_from_slice(rec);
                self.blocks.push(b);
            }
        }
        self.in_mem += 1;
        Ok(())
    }

    fn spill(&mut self) -> Result<(), ReconError> {
        if self.file.is_none() {
            self.file = Some(BufWriter::with_capacity(
                1 << 20,
                tempfile::tempfile().map_err(io_error)?,
            ));
        }
        let w = self.file.as_mut().expect("created above");
        let mut bytes = Vec::new();
        for b in &self.blocks {
            bytes.clear();
            bytes.reserve(b.len() * 8);
            for v in b {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&bytes).map_err(io_error)?;
        }
        self.in_file += self.in_mem;
        self.in_mem = 0;
        self.blocks.clear();
        Ok(())
    }

    /// Records `start..end` into `out` (flattened, cleared first).
    pub(crate) fn read(
        &mut self,
        start: usize,
        end: usize,
        out: &mut Vec<f64>,
    ) -> Result<(), ReconError> {
        out.clear();
        let w = self.width;
        let mut s = start;
        if s < self.in_file {
            let stop = end.min(self.in_file);
            let f = self.file.as_mut().expect("records in the file");
            f.flush().map_err(io_error)?;
            let file = f.get_mut();
            file.seek(SeekFrom::Start((s * w * 8) as u64))
                .map_err(io_error)?;
            let mut bytes = vec![0u8; (stop - s) * w * 8];
            file.read_exact(&mut bytes).map_err(io_error)?;
            file.seek(SeekFrom::End(0)).map_err(io_error)?;
            out.extend(
                bytes
                    .chunks_exact(8)
                    .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
            );
            s = stop;
        }
        while s < end {
            let k = s - self.in_file;
            let (bi, off) = (k / self.block, k % self.block);
            let stop = end.min(s + self.block - off);
            let b = &self.blocks[bi];
            out.extend_from_slice(&b[off * w..(off + stop - s) * w]);
            s = stop;
        }
        Ok(())
    }

    /// The in-memory block `index` (its records flattened, oldest first).
    pub(crate) fn block(&self, index: usize) -> &[f64] {
        &self.blocks[index]
    }

    /// The in-memory block `index`, writable (the smoother overwrites each forward record with
    /// its smoothed output in place).
    pub(crate) fn block_mut(&mut self, index: usize) -> &mut [f64] {
        &mut self.blocks[index]
    }

    /// Number of in-memory blocks.
    pub(crate) fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Drops every record.
    pub(crate) fn clear(&mut self) {
        self.blocks = Vec::new();
        self.in_mem = 0;
        self.file = None;
        self.in_file = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spilled_records_read_back_in_order() {
        let mut s = Store::with_limit(3, 4);
        for i in 0..11 {
            let v = i as f64;
            s.push(&[v, v + 0.5, -v]).unwrap();
        }
        assert_eq!(s.len(), 11);
        let mut out = Vec::new();
        s.read(2, 10, &mut out).unwrap();
        assert_eq!(out.len(), 24);
        for (k, r) in out.chunks(3).enumerate() {
            let v = (k + 2) as f64;
            assert_eq!(r, &[v, v + 0.5, -v]);
        }
    }

    /// Records spanning several in-memory blocks read back in order, whole or in pieces.
    #[test]
    fn records_across_blocks_read_back_in_order() {
        let mut s = Store::new(2);
        let n = 2 * CHUNK + 17;
        for i in 0..n {
            let v = i as f64;
            s.push(&[v, -v]).unwrap();
        }
        assert!(s.in_memory());
        assert_eq!(s.blocks(), 3);
        let mut out = Vec::new();
        for (a, b) in [(0, n), (CHUNK - 3, CHUNK + 5), (2 * CHUNK, n)] {
            s.read(a, b, &mut out).unwrap();
            assert_eq!(out.len(), 2 * (b - a));
            for (k, r) in out.chunks(2).enumerate() {
                let v = (a + k) as f64;
                assert_eq!(r, &[v, -v]);
            }
        }
    }
}
