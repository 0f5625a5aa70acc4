//! The bounded CPU pool: engine calls run on dedicated threads, outside the
//! async runtime, fed by a bounded queue. A full queue refuses at once.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;

/// Why a job did not run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refusal {
    /// Every worker is busy and the queue is full.
    Overloaded,
    /// The job waited past its deadline before a worker took it.
    DeadlineExceeded {
        /// How long it waited.
        waited: Duration,
    },
    /// The pool is shutting down or the job panicked.
    Gone,
}

/// What a job's caller gets back: the result and how long it queued.
#[derive(Debug)]
pub struct Completed<T> {
    /// The job's result.
    pub value: T,
    /// Time between submission and a worker starting it.
    pub queued: Duration,
    /// Time the worker spent on it.
    pub compute: Duration,
}

type Job = Box<dyn FnOnce() + Send + 'static>;

/// Counters the metrics endpoint reads.
#[derive(Debug, Default)]
pub struct PoolGauges {
    /// Jobs waiting for a worker.
    pub queued: AtomicUsize,
    /// Workers running a job.
    pub busy: AtomicUsize,
}

/// N worker threads behind a queue of bounded length.
#[derive(Debug)]
pub struct WorkerPool {
    sender: Mutex<Option<SyncSender<Job>>>,
    workers: usize,
    capacity: usize,
    /// Live counts of queued and running jobs.
    pub gauges: Arc<PoolGauges>,
}

impl WorkerPool {
    /// Starts `workers` threads (at least 1) with room for `queue` waiting jobs.
    pub fn new(workers: usize, queue: usize) -> Self {
        let workers = workers.max(1);
        let (sender, receiver) = sync_channel::<Job>(queue);
        let receiver = Arc::new(Mutex::new(receiver));
        for i in 0..workers {
            let receiver = Arc::clone(&receiver);
            let spawned = std::thread::Builder::new()
                .name(format!("latentpick-worker-{i}"))
                .spawn(move || work(&receiver));
            if let Err(e) = spawned {
                tracing::error!("cannot start worker {i}: {e}");
            }
        }
        Self {
            sender: Mutex::new(Some(sender)),
            workers,
            capacity: queue,
            gauges: Arc::new(PoolGauges::default()),
        }
    }

    /// Number of worker threads.
    pub fn workers(&self) -> usize {
        self.workers
    }

    /// Length of the queue in front of them.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Runs `job` on a worker unless the queue is full or the deadline passes first.
    pub async fn run<T, F>(&self, deadline: Option<Duration>, job: F) -> Result<Completed<T>, Refusal>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let (reply, answer) = oneshot::channel();
        let submitted = Instant::now();
        let gauges = Arc::clone(&self.gauges);
        let task: Job = Box::new(move || {
            gauges.queued.fetch_sub(1, Ordering::SeqCst);
            let queued = submitted.elapsed();
            if let Some(limit) = deadline.filter(|&d| queued > d) {
                let _ = reply.send(Err(Refusal::DeadlineExceeded { waited: queued.max(limit) }));
                return;
            }
            gauges.busy.fetch_add(1, Ordering::SeqCst);
            let started = Instant::now();
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
            gauges.busy.fetch_sub(1, Ordering::SeqCst);
            let result = outcome.map(|value| Completed { value, queued, compute: started.elapsed() });
            let _ = reply.send(result.map_err(|_| Refusal::Gone));
        });
        {
            let guard = self.sender.lock().unwrap_or_else(PoisonError::into_inner);
            let sender = guard.as_ref().ok_or(Refusal::Gone)?;
            self.gauges.queued.fetch_add(1, Ordering::SeqCst);
            match sender.try_send(task) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.gauges.queued.fetch_sub(1, Ordering::SeqCst);
                    return Err(Refusal::Overloaded);
                }
                Err(TrySendError::Disconnected(_)) => {
                    self.gauges.queued.fetch_sub(1, Ordering::SeqCst);
                    return Err(Refusal::Gone);
                }
            }
        }
        answer.await.unwrap_or(Err(Refusal::Gone))
    }

    /// Stops accepting jobs; workers finish what is queued and exit.
    pub fn close(&self) {
        self.sender.lock().unwrap_or_else(PoisonError::into_inner).take();
    }
}

fn work(receiver: &Mutex<Receiver<Job>>) {
    loop {
        let job = {
            let guard = receiver.lock().unwrap_or_else(PoisonError::into_inner);
            guard.recv()
        };
        match job {
            Ok(job) => job(),
            Err(_) => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_full_queue_refuses_at_once_instead_of_waiting() {
        let pool = Arc::new(WorkerPool::new(1, 1));
        let (release, hold) = std::sync::mpsc::channel::<()>();
        let hold = Arc::new(Mutex::new(hold));
        let blocker = {
            let (pool, hold) = (Arc::clone(&pool), Arc::clone(&hold));
            tokio::spawn(async move {
                pool.run(None, move || hold.lock().map(|h| h.recv().is_ok()).unwrap_or(false)).await
            })
        };
        while pool.gauges.busy.load(Ordering::SeqCst) == 0 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let queued = {
            let pool = Arc::clone(&pool);
            tokio::spawn(async move { pool.run(None, || 7).await })
        };
        while pool.gauges.queued.load(Ordering::SeqCst) == 0 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let started = Instant::now();
        let refused = pool.run(None, || 8).await;
        assert!(matches!(refused, Err(Refusal::Overloaded)));
        assert!(started.elapsed() < Duration::from_millis(100), "refusal must not wait");
        release.send(()).expect("release");
        assert!(blocker.await.expect("join").expect("ran").value);
        assert_eq!(queued.await.expect("join").expect("ran").value, 7);
    }

    #[tokio::test]
    async fn a_job_that_waited_past_its_deadline_does_not_run() {
        let pool = Arc::new(WorkerPool::new(1, 4));
        let slow = {
            let pool = Arc::clone(&pool);
            tokio::spawn(
                async move { pool.run(None, || std::thread::sleep(Duration::from_millis(80))).await },
            )
        };
        tokio::time::sleep(Duration::from_millis(10)).await;
        let ran = Arc::new(AtomicUsize::new(0));
        let flag = Arc::clone(&ran);
        let late =
            pool.run(Some(Duration::from_millis(20)), move || flag.fetch_add(1, Ordering::SeqCst)).await;
        assert!(matches!(late, Err(Refusal::DeadlineExceeded { .. })), "{late:?}");
        assert_eq!(ran.load(Ordering::SeqCst), 0);
        assert!(slow.await.expect("join").is_ok());
    }

    #[tokio::test]
    async fn a_panicking_job_is_reported_and_the_worker_survives() {
        let pool = WorkerPool::new(1, 2);
        let crashed = pool.run(None, || -> u32 { panic!("boom") }).await;
        assert!(matches!(crashed, Err(Refusal::Gone)));
        assert_eq!(pool.run(None, || 5).await.expect("after panic").value, 5);
    }
}
