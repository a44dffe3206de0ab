// Researcher study page: poll the stimulus job's progress until it is done or failed.
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  const job = document.getElementById("job");
  if (!job || !["queued", "running"].includes(job.dataset.status)) return;
  const timer = setInterval(async () => {
    const response = await fetch(job.dataset.url, {credentials: "same-origin"});
    if (!response.ok) return;
    const data = await response.json();
    document.getElementById("job-status").textContent = data.status;
    document.getElementById("job-done").textContent = data.done;
    document.getElementById("job-total").textContent = data.total;
    document.getElementById("job-message").textContent = data.message;
    const bar = document.getElementById("job-bar");
    bar.max = data.total || 1;
    bar.value = data.done;
    if (!["queued", "running"].includes(data.status)) clearInterval(timer);
  }, 1000);
});
