// Live progress for the dashboard: one EventSource on /v1/events moves every progress bar of
// the page, updates statuses, and reloads a detail page when its job ends so that its final
// results show. Pages work without it; it only adds the live updates.
"use strict";
(function () {
  const bars = document.querySelectorAll("[data-job]");
  const jobList = document.querySelector("[data-live-jobs]");
  if (bars.length === 0 && !jobList) return;
  const finished = new Set(["succeeded", "failed", "cancelled"]);
  const shown = new Set(Array.from(bars, (b) => b.dataset.job));
  const initialStatus = new Map(
    Array.from(document.querySelectorAll("[data-job-status]"), (s) => [s.dataset.jobStatus, s.textContent.trim()])
  );
  const newest = jobList ? Number(jobList.dataset.liveJobs) : Infinity;
  const firstPage = jobList && !location.search.includes("cursor=") && !location.search.includes("status=");

  function show(id, done, total) {
    document.querySelectorAll(`[data-job-bar="${id}"]`).forEach((bar) => {
      bar.max = Math.max(total, 1);
      bar.value = done;
    });
    document.querySelectorAll(`[data-job-count="${id}"]`).forEach((c) => {
      c.textContent = `${done} / ${total}`;
    });
  }

  const source = new EventSource("/v1/events");
  // The stream's state, for whoever watches the page (the browser tests wait on it).
  source.addEventListener("open", () => {
    document.documentElement.dataset.live = "open";
  });
  source.addEventListener("error", () => {
    document.documentElement.dataset.live = source.readyState === EventSource.CLOSED ? "closed" : "retrying";
  });
  source.addEventListener("progress", (event) => {
    const p = JSON.parse(event.data);
    show(String(p.id), p.done, p.total);
  });
  source.addEventListener("status", (event) => {
    const job = JSON.parse(event.data);
    const id = String(job.id);
    if (!shown.has(id)) {
      // A job submitted after this page was drawn: the first page of the list shows it.
      if (firstPage && job.id > newest) location.reload();
      return;
    }
    show(id, job.progress.done, job.progress.total);
    document.querySelectorAll(`[data-job-status="${id}"]`).forEach((s) => {
      s.textContent = job.status;
      s.className = `status status-${job.status}`;
    });
    const wasFinished = finished.has(initialStatus.get(id));
    if (!jobList && finished.has(job.status) && !wasFinished) {
      source.close();
      location.reload();
    }
  });
})();
