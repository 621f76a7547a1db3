// The lab page's texts by id, from dynalab's translation catalog: GET /api/i18n/{lang}
// answers {id: text} in that language (the English texts are src/dynalab/lab/page_texts.py,
// their translations the catalog's .po files). The ids are the page's: data-i18n="..." in
// index.html, t("...") in lab.js. Placeholders: {name} is replaced by t() (text only: the
// page never parses a text as HTML).
"use strict";

window.dynalabI18n = (function () {
  const tables = {};   // lang -> {id: text}, each fetched once
  let current = null;  // the language t() speaks

  /** The table of `lang`, fetched the first time. */
  async function load(lang) {
    if (!tables[lang]) {
      const resp = await fetch("/api/i18n/" + encodeURIComponent(lang),
                               { headers: { "Accept": "application/json" } });
      if (!resp.ok) throw new Error("GET /api/i18n/" + lang + ": HTTP " + resp.status);
      tables[lang] = await resp.json();
    }
    return tables[lang];
  }

  /** The server's languages and its own language: {languages: [...], default: "en"}. */
  async function languages() {
    const resp = await fetch("/api/i18n", { headers: { "Accept": "application/json" } });
    if (!resp.ok) throw new Error("GET /api/i18n: HTTP " + resp.status);
    return resp.json();
  }

  /** The page's language: the user's choice (`saved`), else the browser's first language
   *  the server speaks (navigator.languages: "es-MX" -> "es"), else the server's. */
  function choose(saved, browser, available, serverDefault) {
    const code = (tag) => String(tag || "").trim().toLowerCase().split(/[-_]/)[0];
    if (saved && available.includes(saved)) return saved;
    for (const tag of browser || []) if (available.includes(code(tag))) return code(tag);
    return available.includes(serverDefault) ? serverDefault : available[0];
  }

  function has(lang) { return Boolean(tables[lang]); }

  /** t() speaks `lang` from now on (its table is loaded: see load()). */
  function use(lang) { current = lang; }

  /** The text `key` in the current language, its {name} placeholders replaced by `vars`. */
  function t(key, vars) {
    const table = tables[current] || {};
    const other = tables.en || {};  // English, the source: it has every id
    let text = table[key] !== undefined ? table[key] : other[key] !== undefined ? other[key] : key;
    for (const [k, v] of Object.entries(vars || {})) text = text.split("{" + k + "}").join(String(v));
    return text;
  }

  return { load: load, languages: languages, choose: choose, has: has, use: use, t: t,
           get lang() { return current; } };
})();
