// The Jupyter widget manager (html-manager 1.x) typesets widget labels through MathJax 2's
// MathJax.Hub.Queue; the book loads MathJax 3, which has no Hub. Give every MathJax object
// (the configuration, then MathJax itself once it replaces it) that one call.
(function () {
  var hub = {Queue: function () {
    var mj = window.MathJax;
    if (mj && mj.typesetPromise) { mj.typesetPromise(); }
  }};
  var current = window.MathJax || {};
  if (!current.Hub) { current.Hub = hub; }
  Object.defineProperty(window, "MathJax", {
    configurable: true,
    get: function () { return current; },
    set: function (value) {
      if (value && typeof value === "object" && !value.Hub) { value.Hub = hub; }
      current = value;
    }
  });
})();
