// The Paracal dashboard: campaign history, uploads with validation preview, jobs with live
// progress, and the result views. Kinematics (forward kinematics, deviations, stick figures,
// observability) is computed by the wasm module built from the same `kinematics` crate as the
// server (web/, static/pkg/); this file only fetches, arranges and draws.
import { api, followJob } from "./api.js";
import { COLORS } from "./charts.js";
import * as views from "./views.js";
import { measureView } from "./measure.js";
import { validateView } from "./validate.js";

const $ = (sel, root = document) => root.querySelector(sel);

export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === "class") el.className = v;
    else if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (k === "html") el.innerHTML = v;
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat())
    if (c != null && c !== false) el.append(c instanceof Node ? c : String(c));
  return el;
}

export function errorBox(e) {
  const box = h("div", { class: "error", role: "alert" }, e.message || String(e));
  if (e.details?.length) {
    const list = h("ul", { class: "error-details" });
    for (const d of e.details) {
      const where = [
        d.line != null ? `line ${d.line}` : null,
        d.column ? `column ${d.column}` : null,
        d.field ? `field ${d.field}` : null,
      ]
        .filter(Boolean)
        .join(", ");
      list.append(h("li", {}, where ? `${where}: ${d.message}` : d.message));
    }
    box.append(list);
  }
  return box;
}

const state = {
  campaigns: [],
  kinds: [],
  models: [],
  campaign: null,
  jobs: [],
  sets: new Map(), // measurement set id -> rows
  tab: "data",
  arm: null,
};
window.paracalState = state;

function status(text) {
  $("#status").textContent = text || "";
}

// The wasm module (static/pkg, built by `cargo xtask web`), loaded in start().
let Arm = null;

export const wasm = {
  arm(model, parameters) {
    // Only the base model's parameters (an identification with effects also lists theirs).
    const info = state.models.find((m) => m.name === model);
    const known = new Set(info ? info.parameters.map((p) => p.name) : []);
    const list = (parameters || []).filter((p) => known.has(p.name));
    return new Arm(model, JSON.stringify(list));
  },
  modelInfo(model) {
    return state.models.find((m) => m.name === model);
  },
};

async function loadCampaigns() {
  state.campaigns = await api("/api/campaigns");
  const list = $("#campaign-list");
  list.innerHTML = "";
  for (const c of state.campaigns) {
    list.append(
      h(
        "li",
        {},
        h(
          "a",
          {
            href: `#/campaigns/${c.id}`,
            "aria-current": state.campaign?.id === c.id ? "page" : null,
          },
          c.name,
          h(
            "small",
            {},
            `${c.row_count} rows · ${c.job_count} jobs · ${c.updated_at?.slice(0, 10) ?? ""}`,
          ),
        ),
      ),
    );
  }
  if (!state.campaigns.length)
    list.append(h("li", { class: "note" }, "No campaigns yet: create one above."));
}

async function loadCampaign(id) {
  const [detail, jobs] = await Promise.all([
    campaignDetail(id),
    api(`/api/jobs?campaign=${id}&limit=200`),
  ]);
  state.campaign = detail;
  state.jobs = jobs; // newest first
  if (!state.arm || !detail.arms.some((a) => a.label === state.arm))
    state.arm = detail.arms[0]?.label ?? null;
}

export async function measurementsOf(campaign, arm) {
  const rows = [];
  for (const s of campaign.measurement_sets) {
    if (!s.arms.includes(arm)) continue;
    if (!state.sets.has(s.id)) {
      const all = [];
      let offset = 0;
      for (;;) {
        const page = await api(`/api/measurement_sets/${s.id}?offset=${offset}&limit=10000`);
        all.push(...page.measurements);
        offset += page.measurements.length;
        if (!page.measurements.length || offset >= s.rows) break;
      }
      state.sets.set(s.id, all);
    }
    rows.push(...state.sets.get(s.id).filter((r) => r.arm === arm));
  }
  return rows;
}

export function jobsOf(kind, arm) {
  return state.jobs.filter(
    (j) => j.kind === kind && (arm == null || j.params?.arm == null || j.params.arm === arm),
  );
}

// ------------------------------------------------------------------------------------
// Home and campaign pages
// ------------------------------------------------------------------------------------

function home() {
  const main = $("#main");
  main.innerHTML = "";
  main.append(
    h("h1", {}, "Paracal"),
    h(
      "p",
      { class: "desc" },
      "Identify the kinematic and stiffness parameters of robot arms from CMM or laser-tracker measurements, see how accurate each arm is (EN ISO 9283), find what the model still misses, and keep the lab's campaign history.",
    ),
  );
  const card = h("div", { class: "card" }, h("h2", {}, "Campaigns"));
  const t = h(
    "table",
    {},
    h(
      "tr",
      {},
      h("th", {}, "name"),
      h("th", {}, "arms"),
      h("th", {}, "rows"),
      h("th", {}, "jobs"),
      h("th", {}, "updated"),
    ),
  );
  for (const c of state.campaigns) {
    t.append(
      h(
        "tr",
        {},
        h("td", {}, h("a", { href: `#/campaigns/${c.id}` }, c.name)),
        h("td", {}, c.arms.join(", ")),
        h("td", {}, c.row_count),
        h("td", {}, c.job_count),
        h("td", {}, c.updated_at?.replace("T", " ").slice(0, 16)),
      ),
    );
  }
  card.append(h("div", { class: "scroll" }, t), archivedCampaigns());
  main.append(card, robotsCard());
  if (state.session?.user?.role === "admin") main.append(usersCard());
}

// The users of a closed server (admins; GET/POST/DELETE /api/users, the same rules as
// `paracal user`). A new user's token is shown once, here, and never again: the server keeps
// only its hash. Revoking keeps the user in the history.
function usersCard() {
  const card = h(
    "div",
    { class: "card", id: "users" },
    h("h2", {}, "Users"),
    h(
      "p",
      { class: "note" },
      "Viewers read; engineers upload, run jobs, archive and restore; admins also manage users and purge.",
    ),
  );
  const list = h("div", { id: "user-list" }, "loading…");
  const msg = h("div", { id: "user-message", "aria-live": "polite" });
  const show = async () => {
    try {
      const users = await api("/api/users");
      list.innerHTML = "";
      const t = h(
        "table",
        {},
        h(
          "tr",
          {},
          h("th", {}, "name"),
          h("th", {}, "role"),
          h("th", {}, "added"),
          h("th", {}, "revoked"),
          h("th", {}, ""),
        ),
      );
      for (const u of users) {
        const when = (at, by) => (at ? `${at.replace("T", " ").slice(0, 16)} by ${by}` : "");
        const revoke =
          u.revoked_at || u.name === state.session.user.name
            ? ""
            : h(
                "button",
                {
                  class: "secondary",
                  "data-revoke-user": u.name,
                  onclick: async () => {
                    if (
                      !confirm(
                        `Revoke ${u.name}'s token? The user stays in the history and can no longer sign in.`,
                      )
                    )
                      return;
                    msg.innerHTML = "";
                    try {
                      await api(`/api/users/${encodeURIComponent(u.name)}`, { method: "DELETE" });
                      await show();
                    } catch (e) {
                      msg.append(errorBox(e));
                    }
                  },
                },
                "Revoke",
              );
        t.append(
          h(
            "tr",
            { "data-user": u.name, class: u.revoked_at ? "revoked" : null },
            h("td", {}, u.name),
            h("td", {}, u.role),
            h("td", {}, when(u.created_at, u.created_by)),
            h("td", {}, when(u.revoked_at, u.revoked_by)),
            h("td", {}, revoke),
          ),
        );
      }
      list.append(h("div", { class: "scroll" }, t));
    } catch (e) {
      list.innerHTML = "";
      list.append(errorBox(e));
    }
  };
  const name = h("input", {
    id: "new-user-name",
    required: true,
    placeholder: "name",
    "aria-label": "new user's name",
  });
  const role = h(
    "select",
    { id: "new-user-role", "aria-label": "new user's role" },
    ["viewer", "engineer", "admin"].map((r) =>
      h("option", { value: r, selected: r === "engineer" ? true : null }, r),
    ),
  );
  const form = h(
    "form",
    {
      id: "new-user",
      class: "form-row",
      onsubmit: async (e) => {
        e.preventDefault();
        msg.innerHTML = "";
        try {
          const added = await api("/api/users", {
            method: "POST",
            json: { name: name.value.trim(), role: role.value },
          });
          name.value = "";
          msg.append(
            h(
              "div",
              { class: "ok", id: "new-user-token" },
              h(
                "p",
                {},
                `Added ${added.name} (${added.role}). Give them this token; it is shown only now:`,
              ),
              h("code", { class: "token" }, added.token),
            ),
          );
          await show();
        } catch (err) {
          msg.append(errorBox(err));
        }
      },
    },
    name,
    role,
    h("button", { type: "submit" }, "Add user"),
  );
  card.append(list, form, msg);
  show();
  return card;
}

// Archived campaigns (a deleted campaign is archived, issue 18): listed on demand, restorable.
function archivedCampaigns() {
  const box = h("div", { id: "archived-campaigns" });
  const show = h(
    "button",
    {
      class: "secondary",
      id: "show-archived-campaigns",
      onclick: async () => {
        box.innerHTML = "";
        try {
          const list = await api("/api/campaigns?archived=true");
          if (!list.length) {
            box.append(h("p", { class: "note" }, "No archived campaigns."));
            return;
          }
          const t = h(
            "table",
            {},
            h(
              "tr",
              {},
              h("th", {}, "name"),
              h("th", {}, "rows"),
              h("th", {}, "archived"),
              h("th", {}, ""),
            ),
          );
          for (const c of list) {
            t.append(
              h(
                "tr",
                {},
                h("td", {}, h("a", { href: `#/campaigns/${c.id}` }, c.name)),
                h("td", {}, c.row_count),
                h("td", {}, `${c.archived_at.replace("T", " ").slice(0, 16)} by ${c.archived_by}`),
                h(
                  "td",
                  {},
                  h(
                    "button",
                    {
                      "data-restore-campaign": String(c.id),
                      onclick: async () => {
                        try {
                          await api(`/api/campaigns/${c.id}/restore`, { method: "POST" });
                          await loadCampaigns();
                          home();
                        } catch (e) {
                          box.append(errorBox(e));
                        }
                      },
                    },
                    "Restore",
                  ),
                ),
              ),
            );
          }
          box.append(h("div", { class: "scroll" }, t));
        } catch (e) {
          box.append(errorBox(e));
        }
      },
    },
    "Archived campaigns",
  );
  return h("div", {}, h("div", { class: "form-row" }, show), box);
}

// Archive the campaign shown (restorable from the home page's "Archived campaigns").
function archiveCampaignButton(c) {
  if (c.archived) {
    return h(
      "p",
      { class: "note", id: "campaign-archived" },
      `Archived ${c.archived.archived_at.replace("T", " ").slice(0, 16)} by ${c.archived.archived_by}: read only until restored (home page, Archived campaigns).`,
    );
  }
  const msg = h("span");
  return h(
    "div",
    { class: "form-row" },
    h(
      "button",
      {
        class: "secondary",
        id: "archive-campaign",
        onclick: async () => {
          if (
            !confirm(
              `Archive campaign "${c.name}"? It leaves the list and takes no uploads or jobs until restored; nothing is deleted.`,
            )
          )
            return;
          try {
            await api(`/api/campaigns/${c.id}`, { method: "DELETE" });
            await loadCampaigns();
            location.hash = "#/";
          } catch (e) {
            msg.append(errorBox(e));
          }
        },
      },
      "Archive campaign",
    ),
    msg,
  );
}

// Serial robots of one's own (POST /api/robots): the --model-file JSON or TOML, checked by
// the server as the command line checks it; an arm then names the robot as its model.
function robotsCard() {
  const card = h(
    "div",
    { class: "card", id: "robots" },
    h("h2", {}, "Robots of your own"),
    h(
      "p",
      { class: "note" },
      "A serial robot's modified DH table as JSON or TOML (docs/real-robots.md). Once stored, an arm can use it as its model.",
    ),
  );
  const list = h("div", { id: "robot-list" }, "loading…");
  const msg = h("div", { id: "robot-message" });
  const input = h("input", {
    type: "file",
    id: "robot-file",
    accept: ".json,.toml,application/json,application/toml",
  });
  const show = async () => {
    try {
      const robots = await api("/api/robots");
      list.innerHTML = "";
      if (!robots.length) {
        list.append(h("p", { class: "note" }, "None yet."));
        return;
      }
      const t = h(
        "table",
        {},
        h(
          "tr",
          {},
          h("th", {}, "name"),
          h("th", {}, "joints"),
          h("th", {}, "source"),
          h("th", {}, "added by"),
          h("th", {}, "added"),
        ),
      );
      for (const r of robots)
        t.append(
          h(
            "tr",
            { "data-robot": r.name },
            h("td", {}, r.name),
            h("td", {}, r.joints),
            h("td", {}, r.description.source || ""),
            h("td", {}, r.created_by),
            h("td", {}, r.created_at.replace("T", " ").slice(0, 16)),
          ),
        );
      list.append(t);
    } catch (e) {
      list.innerHTML = "";
      list.append(errorBox(e));
    }
  };
  input.addEventListener("change", async () => {
    const file = input.files[0];
    if (!file) return;
    msg.innerHTML = "";
    try {
      const text = await file.text();
      const toml = file.name.toLowerCase().endsWith(".toml");
      const r = await api("/api/robots", {
        method: "POST",
        body: text,
        contentType: toml ? "application/toml" : "application/json",
      });
      msg.append(h("p", { class: "ok" }, `stored robot ${r.name} (${r.joints} joints)`));
      await show();
    } catch (e) {
      msg.append(errorBox(e));
    }
    input.value = "";
  });
  card.append(
    list,
    h("div", { class: "form-row" }, h("label", { for: "robot-file" }, "Add a robot file "), input),
    msg,
  );
  show();
  return card;
}

const TABS = [
  ["data", "Data & jobs"],
  ["deviations", "3D deviations"],
  ["accuracy", "Accuracy"],
  ["parameters", "Parameters"],
  ["observability", "Observability"],
  ["diagnosis", "Diagnosis"],
  ["validate", "Validation"],
  ["stiffness", "Stiffness"],
  ["selfcal", "Self-calibration"],
  ["measure", "CMM preprocessing"],
];

async function campaignPage(id, tab) {
  state.tab = tab || state.tab || "data";
  if (!TABS.some(([k]) => k === state.tab)) state.tab = "data";
  if (state.campaign?.id !== id) state.sets.clear();
  await loadCampaign(id);
  await loadCampaigns();
  const c = state.campaign;
  const main = $("#main");
  main.innerHTML = "";
  const armSelect = h(
    "select",
    {
      id: "arm-select",
      "aria-label": "arm",
      onchange: (e) => {
        state.arm = e.target.value;
        renderTab();
      },
    },
    c.arms.map((a) =>
      h(
        "option",
        { value: a.label, selected: a.label === state.arm ? true : null },
        `arm ${a.label} (${a.layout}, ${a.rows} rows)`,
      ),
    ),
  );
  main.append(
    h("h1", {}, c.name),
    h("p", { class: "desc" }, c.description || ""),
    archiveCampaignButton(c),
    h(
      "div",
      { class: "form-row" },
      c.arms.length
        ? h("label", {}, "Arm", armSelect)
        : h(
            "span",
            { class: "note" },
            c.measurement_sets.length
              ? "No single-arm measurements (self-calibration sets only)."
              : "No measurements yet: drop a CSV file below.",
          ),
    ),
  );
  const tabs = h("div", { class: "tabs", role: "tablist", "aria-label": "views" });
  for (const [key, label] of TABS) {
    tabs.append(
      h(
        "button",
        {
          role: "tab",
          id: `tab-${key}`,
          "aria-selected": String(key === state.tab),
          "aria-controls": "panel",
          tabindex: key === state.tab ? "0" : "-1",
          onclick: () => {
            location.hash = `#/campaigns/${id}/${key}`;
          },
          onkeydown: (e) => {
            const i = TABS.findIndex(([k]) => k === key);
            const j =
              e.key === "ArrowRight"
                ? (i + 1) % TABS.length
                : e.key === "ArrowLeft"
                  ? (i + TABS.length - 1) % TABS.length
                  : -1;
            if (j >= 0) {
              e.preventDefault();
              location.hash = `#/campaigns/${id}/${TABS[j][0]}`;
            }
          },
        },
        label,
      ),
    );
  }
  main.append(
    tabs,
    h("section", { id: "panel", role: "tabpanel", "aria-labelledby": `tab-${state.tab}` }),
  );
  await renderTab();
  $(`#tab-${state.tab}`)?.focus({ preventScroll: true });
}

export async function renderTab() {
  const panel = $("#panel");
  if (!panel) return;
  panel.innerHTML = "";
  panel.dataset.ready = "false";
  const ctx = {
    state,
    api,
    h,
    errorBox,
    wasm,
    measurementsOf,
    jobsOf,
    runJob,
    refresh: () => refreshCampaign(),
    COLORS,
  };
  try {
    const view = {
      data: views.dataView,
      deviations: views.deviationsView,
      accuracy: views.accuracyView,
      parameters: views.parametersView,
      observability: views.observabilityView,
      diagnosis: views.diagnosisView,
      stiffness: views.stiffnessView,
      selfcal: views.selfcalView,
      measure: measureView,
      validate: validateView,
    }[state.tab];
    await view(panel, ctx);
  } catch (e) {
    console.warn(e);
    panel.append(errorBox(e));
  }
  panel.dataset.ready = "true";
}

// After an upload or a job: the whole campaign page again (its header lists the arms).
async function refreshCampaign() {
  if (!state.campaign) return;
  const y = window.scrollY;
  await campaignPage(state.campaign.id, state.tab);
  window.scrollTo(0, y);
}

// Submits a job and follows its progress into `row` (a progress element from views).
export async function runJob(body, onUpdate) {
  const id = state.campaign.id;
  const { id: jobId } = await api(`/api/campaigns/${id}/jobs`, { method: "POST", json: body });
  const job = await followJob(jobId, onUpdate);
  return job;
}

async function route() {
  const m = location.hash.match(/^#\/campaigns\/(\d+)(?:\/(\w+))?/);
  try {
    if (m) await campaignPage(Number(m[1]), m[2]);
    else {
      state.campaign = null;
      await loadCampaigns();
      home();
    }
    status("");
  } catch (e) {
    const main = $("#main");
    main.innerHTML = "";
    main.append(h("h1", {}, "Paracal"), errorBox(e));
  }
}

// Who is signed in, top right: the name and role with a sign-out, or a sign-in on a closed
// server, or nothing on an open one.
function showWho(session) {
  const who = $("#who");
  who.innerHTML = "";
  state.session = session;
  document.body.dataset.role = session?.user?.role || (session?.open ? "open" : "");
  if (!session || session.open) return;
  // Viewers and visitors cannot create campaigns; the server would refuse anyway.
  $("#new-campaign").hidden = !session.user || session.user.role === "viewer";
  if (session.user) {
    who.append(
      h("span", { id: "signed-in-as" }, `${session.user.name} (${session.user.role})`),
      " ",
      h(
        "button",
        {
          type: "button",
          id: "sign-out",
          class: "link",
          onclick: async () => {
            await api("/api/session", { method: "DELETE" }).catch(() => null);
            location.reload();
          },
        },
        "Sign out",
      ),
    );
  } else {
    who.append(
      h("details", { class: "sign-in" }, h("summary", {}, "Sign in"), signInForm("sign-in")),
    );
  }
}

function signInForm(id) {
  const input = h("input", {
    id: `${id}-token`,
    type: "password",
    required: true,
    autocomplete: "current-password",
    placeholder: "pc_…",
  });
  const form = h(
    "form",
    {
      id,
      class: "sign-in-form",
      onsubmit: async (e) => {
        e.preventDefault();
        form.querySelector(".error")?.remove();
        try {
          await api("/api/session", { method: "POST", json: { token: input.value.trim() } });
          location.reload();
        } catch (err) {
          form.append(errorBox(err));
        }
      },
    },
    h("label", { for: `${id}-token` }, "Token"),
    input,
    h("button", { type: "submit" }, "Sign in"),
  );
  return form;
}

// A campaign by id; an archived one is read with ?archived=true (its sets then include the
// archived ones, which the views list apart).
async function campaignDetail(id) {
  try {
    return await api(`/api/campaigns/${id}`);
  } catch (e) {
    if (e.status !== 404 || !e.message.includes("archived")) throw e;
    const c = await api(`/api/campaigns/${id}?archived=true`);
    c.measurement_sets = c.measurement_sets.filter((s) => !s.archived);
    return c;
  }
}

// The sidebar's campaign list follows the lab's changes, made in this page or by anybody
// else on any server of the database (GET /api/events); a burst of changes is one reload.
function followLists() {
  if (typeof EventSource === "undefined") return;
  const source = new EventSource("/api/events");
  let pending = null;
  source.addEventListener("campaigns", () => {
    clearTimeout(pending);
    pending = setTimeout(() => loadCampaigns().catch(() => {}), 300);
  });
}

async function start() {
  $("#new-campaign").addEventListener("submit", async (e) => {
    e.preventDefault();
    const input = $("#new-campaign-name");
    try {
      const { id } = await api("/api/campaigns", {
        method: "POST",
        json: { name: input.value.trim() },
      });
      input.value = "";
      location.hash = `#/campaigns/${id}/data`;
    } catch (err) {
      $("#new-campaign").append(errorBox(err));
    }
  });
  const session = await api("/api/session").catch(() => null);
  showWho(session);
  if (session?.reads_need_token && !session.user) {
    // A closed server shows nothing before the sign-in.
    $("#main").innerHTML = "";
    $("#main").append(
      h("h1", {}, "Sign in"),
      h(
        "p",
        {},
        "This Paracal server keeps its campaigns for its users. Paste the token you were given " +
          "(an admin prints it with ",
        h("code", {}, "paracal user add NAME --role engineer"),
        ").",
      ),
      signInForm("sign-in-main"),
    );
    status("");
    document.body.dataset.ready = "true";
    return;
  }
  status("loading the wasm module…");
  try {
    let pkg;
    try {
      pkg = await import("../pkg/paracal_web.js");
      await pkg.default();
    } catch (e) {
      throw new Error(
        `the dashboard's wasm module did not load (${e.message}); build it with \`cargo xtask web\``,
      );
    }
    Arm = pkg.Arm;
    state.models = JSON.parse(pkg.models());
    state.kinds = await api("/api/job_kinds");
  } catch (e) {
    $("#main").innerHTML = "";
    $("#main").append(errorBox(e));
    status("");
    return;
  }
  window.addEventListener("hashchange", route);
  await route();
  followLists();
  // Time from navigation start to the first view drawn and usable (reported by the tests).
  window.paracalReadyMs = performance.now();
  document.body.dataset.ready = "true";
}

start();
