// Researcher study page: live progress of the study, of its stimulus job and of walk previews being
// rendered, polled from the JSON API.
"use strict";

async function fetchJSON(url) {
  const response = await fetch(url, {credentials: "same-origin"});
  return response.ok ? response.json() : null;
}

function pollProgress(box) {
  setInterval(async () => {
    const data = await fetchJSON(box.dataset.url);
    if (!data) return;
    box.querySelectorAll("[data-field]").forEach((span) => {
      const value = data[span.dataset.field];
      span.textContent = span.dataset.field === "median_time_s" ? (value == null ? "—" : `${Math.round(value)} s`) : value;
    });
    document.querySelectorAll("[data-answers-for]").forEach((cell) => {  // answers per participant
      cell.textContent = data.answers[cell.dataset.answersFor] ?? cell.textContent;
    });
  }, 5000);
}

function pollJob(job) {
  const timer = setInterval(async () => {
    const data = await fetchJSON(job.dataset.url);
    if (!data) return;
    document.getElementById("job-status").textContent = data.status;
    document.getElementById("job-done").textContent = data.done;
    document.getElementById("job-total").textContent = data.total;
    document.getElementById("job-message").textContent = data.message;
    const bar = document.getElementById("job-bar");
    bar.max = data.total || 1;
    bar.value = data.done;
    if (!["queued", "running"].includes(data.status)) clearInterval(timer);
  }, 1000);
}

function pollPreview(note) {  // a walk preview the worker is rendering: show it once its job is done
  const timer = setInterval(async () => {
    const data = await fetchJSON(note.dataset.previewJob);
    if (!data || ["queued", "running"].includes(data.status)) return;
    clearInterval(timer);
    if (data.status !== "done") {
      note.className = "error";
      note.textContent = `Preview failed: ${data.message}`;
      return;
    }
    const details = document.createElement("details");
    details.className = "preview";
    details.open = true;
    const summary = document.createElement("summary");
    summary.textContent = "Walk on their avatar";
    const video = document.createElement("video");
    Object.assign(video, {controls: true, muted: true, playsInline: true, preload: "metadata", width: 480,
                          src: note.dataset.previewSrc});
    details.append(summary, video);
    note.replaceWith(details);
  }, 2000);
}

document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll("[data-preview-job]").forEach(pollPreview);
  const progress = document.getElementById("progress");
  if (progress) pollProgress(progress);
  const job = document.getElementById("job");
  if (job && ["queued", "running"].includes(job.dataset.status)) pollJob(job);
});
