BODY{
}
