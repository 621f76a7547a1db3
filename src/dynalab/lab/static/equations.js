/* The model's equations on the page: LaTeX rows (GET /api/models/{name}, equations_latex)
   rendered by the vendored KaTeX; when there are none or any row fails to render, the plain
   text alone is shown (the text stays under its own toggle either way: it also holds the notes). */
(function () {
  "use strict";

  function render(rows, box) {
    const divs = rows.map((row) => {
      const div = document.createElement("div");
      div.className = "equation";
      // Inline mode: KaTeX lets the browser break a long row after its + and = signs (a
      // display block would not wrap in the narrow panel). throwOnError: a row KaTeX cannot
      // read fails the whole block (fallback below); trust stays false (no \href, \htmlClass).
      window.katex.render(String(row), div, { displayMode: false, throwOnError: true, trust: false });
      return div;
    });
    box.replaceChildren(...divs);
  }

  /** Show `rows` in `mathBox`, or the text toggle `textBox` open; returns true when rendered. */
  function show(mathBox, textBox, rows) {
    let rendered = false;
    if (Array.isArray(rows) && rows.length > 0 && window.katex) {
      try {
        render(rows, mathBox);
        rendered = true;
      } catch (err) {
        mathBox.replaceChildren();
      }
    } else {
      mathBox.replaceChildren();
    }
    mathBox.hidden = !rendered;
    textBox.open = !rendered;
    return rendered;
  }

  window.dynalabEquations = { show: show };
})();
