use triple_buffer::{Input, Output, triple_buffer};

/// Creates a connected writer/reader pair holding `initial` until the first write.
///
/// A lock-free single-slot exchange between two threads (a thin wrapper over `triple_buffer`):
/// the writer publishes whole values, the reader always gets the newest one without waiting.
/// Every hand-off to and from the servo thread goes through one of these.
pub fn slot<T: Clone + Send>(initial: T) -> (SlotWriter<T>, SlotReader<T>) {
    let (input, output) = triple_buffer(&(0u64, initial));
    (
        SlotWriter { input, sequence: 0 },
        SlotReader {
            output,
            last_sequence: 0,
        },
    )
}

/// The writing end of a [`slot`]. Writing never blocks and, for types without heap data,
/// never allocates.
pub struct SlotWriter<T: Send> {
    input: Input<(u64, T)>,
    sequence: u64,
}

impl<T: Send> SlotWriter<T> {
    /// Publishes `value`; the reader sees it on its next read.
    pub fn write(&mut self, value: T) {
        self.sequence = self.sequence.wrapping_add(1);
        self.input.write((self.sequence, value));
    }

    /// How many values have been written.
    pub fn written(&self) -> u64 {
        self.sequence
    }
}

impl<T: Send> std::fmt::Debug for SlotWriter<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SlotWriter")
            .field("written", &self.sequence)
            .finish()
    }
}

/// The reading end of a [`slot`].
pub struct SlotReader<T: Send> {
    output: Output<(u64, T)>,
    last_sequence: u64,
}

impl<T: Send> SlotReader<T> {
    /// The newest value written (the initial one before any write).
    pub fn read(&mut self) -> &T {
        let (sequence, value) = self.output.read();
        self.last_sequence = *sequence;
        value
    }

    /// The newest value and whether it is new since the previous read.
    pub fn read_new(&mut self) -> (&T, bool) {
        let before = self.last_sequence;
        let (sequence, value) = self.output.read();
        self.last_sequence = *sequence;
        (value, *sequence != before)
    }

    /// The sequence number of the value last read (0: the initial value; the n-th write is n).
    pub fn sequence(&self) -> u64 {
        self.last_sequence
    }
}

impl<T: Send> std::fmt::Debug for SlotReader<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SlotReader")
            .field("last_sequence", &self.last_sequence)
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newest_value_wins_and_newness_is_reported() {
        let (mut w, mut r) = slot(0u32);
        assert_eq!(*r.read(), 0);
        assert_eq!(r.read_new(), (&0, false));
        w.write(1);
        w.write(2);
        assert_eq!(r.read_new(), (&2, true));
        assert_eq!(r.read_new(), (&2, false));
        assert_eq!(r.sequence(), 2);
        assert_eq!(w.written(), 2);
    }

    #[test]
    fn crosses_threads() {
        let (mut w, mut r) = slot(0u64);
        let t = std::thread::spawn(move || {
            for i in 1..=1000 {
                w.write(i);
            }
        });
        t.join().unwrap();
        assert_eq!(*r.read(), 1000);
    }
}
