//! A pool of ONNX Runtime sessions of one model.
//!
//! `Session::run` takes `&mut self`, so one session serves one caller at a
//! time. The pool holds several and lends each to one caller; a caller that
//! finds none free waits for the next to come back.

use std::sync::{Condvar, Mutex, PoisonError};

/// Sessions (or anything else that must be used by one caller at a time) lent out one per caller.
#[derive(Debug)]
pub struct SessionPool<S> {
    free: Mutex<Vec<S>>,
    returned: Condvar,
    size: usize,
}

impl<S> SessionPool<S> {
    /// A pool of the given members; an empty list is rejected by the callers that build pools.
    pub fn new(members: Vec<S>) -> Self {
        let size = members.len();
        Self { free: Mutex::new(members), returned: Condvar::new(), size }
    }

    /// How many members the pool holds in all.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Runs `f` with a member of the pool, waiting for one to be free.
    /// The member goes back even if `f` panics.
    pub fn with<R>(&self, f: impl FnOnce(&mut S) -> R) -> R {
        let mut lent = Lent { pool: self, member: Some(self.take()) };
        let member = lent.member.as_mut().expect("a member was just taken");
        f(member)
    }

    /// Takes every member out of the pool (waiting for each to come back)
    /// until the guard drops; [`Held::alone`] then lends one at a time, so a
    /// warm-up run under each in turn reaches every member.
    pub fn hold_all(&self) -> Held<'_, S> {
        Held { pool: self, held: (0..self.size).map(|_| Some(self.take())).collect() }
    }

    fn take(&self) -> S {
        let mut free = self.free.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            if let Some(member) = free.pop() {
                return member;
            }
            free = self.returned.wait(free).unwrap_or_else(PoisonError::into_inner);
        }
    }

    fn give_back(&self, member: S) {
        self.free.lock().unwrap_or_else(PoisonError::into_inner).push(member);
        self.returned.notify_one();
    }
}

/// Every member of a pool, held out of it by [`SessionPool::hold_all`];
/// they go back when it drops.
#[derive(Debug)]
pub struct Held<'a, S> {
    pool: &'a SessionPool<S>,
    held: Vec<Option<S>>,
}

impl<S> Held<'_, S> {
    /// How many members are held.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// Whether the pool had no members.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// Runs `f` with member `index` (modulo their count) the only one free
    /// in the pool, so that every call `f` makes to the pool gets that
    /// member; `f` alone must use the pool meanwhile.
    pub fn alone<R>(&mut self, index: usize, f: impl FnOnce() -> R) -> R {
        let index = index % self.held.len().max(1);
        let Some(member) = self.held.get_mut(index).and_then(Option::take) else { return f() };
        self.pool.give_back(member);
        let result = f();
        self.held[index] = Some(self.pool.take());
        result
    }
}

impl<S> Drop for Held<'_, S> {
    fn drop(&mut self) {
        let mut free = self.pool.free.lock().unwrap_or_else(PoisonError::into_inner);
        free.extend(self.held.drain(..).flatten());
        self.pool.returned.notify_all();
    }
}

/// A member on loan; returns it to the pool when dropped.
struct Lent<'a, S> {
    pool: &'a SessionPool<S>,
    member: Option<S>,
}

impl<S> Drop for Lent<'_, S> {
    fn drop(&mut self) {
        if let Some(member) = self.member.take() {
            self.pool.give_back(member);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Barrier;
    use std::time::Duration;

    use super::*;

    #[test]
    fn lending_each_held_member_alone_reaches_every_member_once() {
        let pool = SessionPool::new(vec![10u32, 11, 12]);
        let mut met = Vec::new();
        {
            let mut held = pool.hold_all();
            assert_eq!(held.len(), 3);
            for i in 0..held.len() {
                let (first, second) = held.alone(i, || (pool.with(|m| *m), pool.with(|m| *m)));
                assert_eq!(first, second, "the same member every call");
                met.push(first);
            }
        }
        met.sort_unstable();
        assert_eq!(met, vec![10, 11, 12]);
        // All back afterwards: three callers at once each get one.
        let got = Mutex::new(Vec::new());
        let start = Barrier::new(3);
        std::thread::scope(|s| {
            for _ in 0..3 {
                s.spawn(|| {
                    pool.with(|m| {
                        start.wait();
                        got.lock().expect("got").push(*m);
                    })
                });
            }
        });
        let mut got = got.into_inner().expect("got");
        got.sort_unstable();
        assert_eq!(got, vec![10, 11, 12]);
    }

    #[test]
    fn two_members_serve_two_callers_at_once_and_no_more() {
        let pool = SessionPool::new(vec![0u32, 1]);
        let (busy, peak) = (AtomicUsize::new(0), AtomicUsize::new(0));
        let start = Barrier::new(4);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    start.wait();
                    pool.with(|member| {
                        let now = busy.fetch_add(1, Ordering::SeqCst) + 1;
                        peak.fetch_max(now, Ordering::SeqCst);
                        std::thread::sleep(Duration::from_millis(30));
                        *member += 10;
                        busy.fetch_sub(1, Ordering::SeqCst);
                    });
                });
            }
        });
        assert_eq!(peak.load(Ordering::SeqCst), 2, "both members in use at once, never three");
        let mut members = pool.free.into_inner().expect("not poisoned");
        members.sort();
        assert_eq!(members.iter().sum::<u32>(), 1 + 40, "four uses, all returned");
    }

    #[test]
    fn a_member_comes_back_after_a_panic() {
        let pool = SessionPool::new(vec![7u32]);
        let crashed =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pool.with(|_| panic!("boom"))));
        assert!(crashed.is_err());
        assert_eq!(pool.with(|m| *m), 7);
    }
}
