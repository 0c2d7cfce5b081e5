// The widget manager finds its own files (icon fonts) through RequireJS module paths; point them
// at the copy the book serves (_static/vendor), not at the page's folder.
(function () {
  var base = document.currentScript.src.replace(/minirt-require-config\.js.*$/, "vendor/");
  require.config({paths: {"@jupyter-widgets/html-manager": base + "html-manager"}});
})();
