use std::cell::RefCell;

/// Buffers kept per thread at most.
const KEEP: usize = 64;

thread_local! {
    static FREE: RefCell<Vec<Vec<f64>>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of `len` zeros: the most recently given buffer that holds
/// `len` without growing (a smaller one would be reallocated and copied),
/// else a new one.
pub fn take(len: usize) -> Vec<f64> {
    let mut v = FREE
        .with(|f| {
            let mut f = f.borrow_mut();
            let fit = f.iter().rposition(|v| v.capacity() >= len)?;
            Some(f.swap_remove(fit))
        })
        .unwrap_or_else(|| Vec::with_capacity(len));
    v.clear();
    v.resize(len, 0.0);
    v
}

/// Returns `v` for reuse by [`take`] on this thread.
pub fn give(v: Vec<f64>) {
    FREE.with(|f| {
        let mut f = f.borrow_mut();
        if f.len() < KEEP {
            f.push(v);
        }
    });
}
