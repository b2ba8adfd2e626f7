//! The bounded executor for CPU-heavy jobs (inference, ground truth): a fixed number of jobs
//! run at once (each already spreads its work over every core through rayon), a bounded number
//! wait, and the rest are turned away at once ([`QueueError::Full`], answered 503 +
//! `Retry-After`) instead of piling up.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use tokio::sync::Semaphore;

use super::AppError;

/// Why a job did not run to the end.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    /// Every slot, running and waiting, is taken.
    #[error("{limit} jobs are running or queued, the limit; retry shortly")]
    Full {
        /// Running plus waiting slots.
        limit: usize,
    },
    /// The job panicked or was cancelled.
    #[error("the job failed: {0}")]
    Failed(String),
}

impl From<QueueError> for AppError {
    fn from(e: QueueError) -> Self {
        match e {
            QueueError::Full { limit } => {
                Self::overloaded(format!("{limit} inference jobs are running or queued, the limit; retry shortly"), 1)
            }
            QueueError::Failed(_) => Self::internal(e),
        }
    }
}

/// The bounded executor for CPU-heavy jobs.
#[derive(Debug)]
pub struct WorkQueue {
    permits: Arc<Semaphore>,
    admitted: Arc<AtomicUsize>,
    running: usize,
    waiting: usize,
}

/// Decrements the admitted count when a job ends, however it ends (also when the client left).
struct Admission(Arc<AtomicUsize>);

impl Drop for Admission {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

impl WorkQueue {
    /// `running` jobs at once (at least 1), `waiting` more queued.
    pub fn new(running: usize, waiting: usize) -> Self {
        let running = running.max(1);
        Self { permits: Arc::new(Semaphore::new(running)), admitted: Arc::new(AtomicUsize::new(0)), running, waiting }
    }

    /// Jobs admitted and not yet finished (running + waiting).
    pub fn depth(&self) -> usize {
        self.admitted.load(Ordering::Acquire)
    }

    /// Runs `job` on the blocking pool once a slot is free, or refuses at once when the queue
    /// is full. A job keeps its slot until it finishes, even if the client has gone.
    pub async fn run<T, F>(&self, job: F) -> Result<T, QueueError>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let before = self.admitted.fetch_add(1, Ordering::AcqRel);
        let admission = Admission(self.admitted.clone());
        let limit = self.running.saturating_add(self.waiting);
        if before >= limit {
            drop(admission);
            return Err(QueueError::Full { limit });
        }
        let permit = self.permits.clone().acquire_owned().await.map_err(|e| QueueError::Failed(e.to_string()))?;
        tokio::task::spawn_blocking(move || {
            let _keep = (permit, admission);
            job()
        })
        .await
        .map_err(|e| QueueError::Failed(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_full_queue_rejects_at_once_and_recovers() {
        let q = Arc::new(WorkQueue::new(1, 1));
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let rx = Arc::new(std::sync::Mutex::new(rx));
        let spawn = |q: Arc<WorkQueue>, rx: Arc<std::sync::Mutex<std::sync::mpsc::Receiver<()>>>| {
            tokio::spawn(async move { q.run(move || rx.lock().map(|r| r.recv().is_ok()).unwrap_or(false)).await })
        };
        let a = spawn(q.clone(), rx.clone());
        let b = spawn(q.clone(), rx.clone());
        while q.depth() < 2 {
            tokio::task::yield_now().await;
        }
        let e = AppError::from(q.run(|| ()).await.unwrap_err());
        assert_eq!(e.status.as_u16(), 503);
        assert_eq!(e.retry_after, Some(1));
        tx.send(()).unwrap();
        tx.send(()).unwrap();
        assert!(a.await.unwrap().unwrap() && b.await.unwrap().unwrap());
        assert_eq!(q.depth(), 0);
        assert!(q.run(|| 7).await.is_ok_and(|v| v == 7));
    }
}
